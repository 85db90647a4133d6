//! The front door of visual and tactile fusion (paper Section V): a checked
//! scenario and its candidate sites ([`Setup`]), with a backend to score
//! contact subsets (eq. 60) on.

use crate::backend::{self, BackendChoice, Scorer};
use crate::error::Result;
use crate::progress::{NoProgress, Progress};
use crate::tactile::Setup;
use crate::tactile::problem::ContactProblem;
use crate::tactile::select::{Selection, Strategy, select_with};
use crate::tactile::trial::{TrialRecord, TrialSettings, TrialsReport, run_trials};
use crate::tracking::scorer::Backend;

/// A tactile scenario, prepared once, and a backend to select contacts with.
pub struct TactileEngine {
    setup: Setup,
    scorer: Box<dyn Scorer>,
    fallback: Option<String>,
}

impl TactileEngine {
    /// The engine of `setup` on the chosen backend (`auto` falls back to
    /// `cpu` without a hardware GPU, saying why in [`Self::fallback`]).
    pub fn new(setup: Setup, choice: BackendChoice) -> Result<TactileEngine> {
        let created = backend::create(choice)?;
        Ok(TactileEngine { setup, scorer: created.backend, fallback: created.fallback })
    }

    /// [`Self::new`] of the scenario file at `path` (SPEC 2; its model file
    /// is read beside it).
    pub fn load(path: impl AsRef<std::path::Path>, choice: BackendChoice) -> Result<TactileEngine> {
        TactileEngine::new(Setup::load(path)?, choice)
    }

    /// The checked scenario, its model and its candidate sites.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    /// The backend's short name (`"cpu"`, `"gpu"`, `"reference"`).
    pub fn backend_name(&self) -> &'static str {
        Backend::name(self.scorer.as_ref())
    }

    /// Why `auto` chose `cpu`, when it did.
    pub fn fallback(&self) -> Option<&str> {
        self.fallback.as_deref()
    }

    /// The `k` contact sites `strategy` chooses in `problem` (eq. 60); `seed`
    /// draws the random strategy's sites.
    pub fn select(&self, problem: &ContactProblem, strategy: Strategy, k: usize, seed: u64) -> Result<Selection> {
        use rand_core::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        select_with(strategy, self.scorer.as_ref(), problem, k, &mut rng, &NoProgress)
    }

    /// Monte-Carlo trials of the whole pipeline (camera pass, contact
    /// selection, tactile update) under `settings`.
    pub fn trials(&self, settings: &TrialSettings) -> Result<TrialsReport> {
        self.trials_with(settings, &NoProgress, &mut |_| Ok(()))
    }

    /// [`Self::trials`], advancing `progress` by the subsets scored and
    /// handing each finished trial's records to `sink` (in trial order).
    pub fn trials_with(
        &self,
        settings: &TrialSettings,
        progress: &dyn Progress,
        sink: &mut dyn FnMut(&[TrialRecord]) -> Result<()>,
    ) -> Result<TrialsReport> {
        run_trials(&self.setup, settings, self.scorer.as_ref(), progress, sink)
    }
}
