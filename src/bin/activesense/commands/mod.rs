//! One file per command of the program; `main.rs` parses the arguments and
//! calls these, which print.

pub(crate) mod bench;
pub(crate) mod devices;
pub(crate) mod plan;
pub(crate) mod simulate;
pub(crate) mod study;
pub(crate) mod tactile;

use activesense::{Detection, Scenario, ScoreForm};

/// Score settings given on the command line, overriding the scenario's
/// `score` (SPEC 1.4, 1.7, 1.8).
#[derive(clap::Args, Debug, Clone, Default)]
pub(crate) struct ScoreArgs {
    /// Score form, instead of the scenario's `score.form`.
    #[arg(long, value_enum)]
    pub form: Option<ScoreForm>,
    /// λ, instead of the scenario's `score.lambda`.
    #[arg(long)]
    pub lambda: Option<f64>,
    /// The constrained form's `d_safe`, instead of the scenario's `score.d_safe`.
    #[arg(long)]
    pub d_safe: Option<f64>,
    /// Detection model, instead of the scenario's `score.detection`.
    #[arg(long, value_enum)]
    pub detection: Option<Detection>,
    /// Weight μ of the search term for lost tracks, instead of the
    /// scenario's `score.search_weight` (docs/design/reacquisition.md).
    #[arg(long)]
    pub search_weight: Option<f64>,
}

impl ScoreArgs {
    /// Loads the scenario or table file at `path` (a table has `"kind":
    /// "tables"`) with these overrides. A table carries its own detection
    /// weights, so `--detection` is an error there.
    pub(crate) fn load_input(&self, path: &std::path::Path) -> activesense::Result<activesense::engine::Input> {
        use activesense::engine::Input;
        let text = read(path)?;
        if !activesense::placement::file::is_tables(&text) {
            return self.scenario(&text).map(Input::Scenario);
        }
        if self.detection.is_some() {
            return Err(activesense::Error::invalid(
                "--detection",
                "a placement table carries its own detection weights (p); build the table with the model you want",
            ));
        }
        let t = activesense::placement::file::from_json(&text)?;
        let mut score = *t.score();
        score.form = self.form.unwrap_or(score.form);
        score.lambda = self.lambda.unwrap_or(score.lambda);
        score.d_safe = self.d_safe.or(score.d_safe);
        score.search_weight = self.search_weight.unwrap_or(score.search_weight);
        t.with_score(score).map(Input::Tables)
    }

    /// Loads the scenario at `path` with these overrides, validated (a bad
    /// value names its `score.` field).
    pub(crate) fn load(&self, path: &std::path::Path) -> activesense::Result<Scenario> {
        let text = read(path)?;
        if activesense::placement::file::is_tables(&text) {
            return Err(activesense::Error::invalid(
                "scenario",
                "this is a placement table (one step, no arms or truth); this command needs a scenario",
            ));
        }
        self.scenario(&text)
    }

    /// The scenario of `text` with these overrides, validated.
    fn scenario(&self, text: &str) -> activesense::Result<Scenario> {
        let mut s = Scenario::from_json(text)?;
        if let Some(f) = self.form {
            s.score.form = f;
        }
        if let Some(l) = self.lambda {
            s.score.lambda = l;
        }
        if let Some(d) = self.d_safe {
            s.score.d_safe = d;
        }
        if let Some(d) = self.detection {
            s.score.detection = d;
        }
        if let Some(w) = self.search_weight {
            s.score.search_weight = w;
        }
        s.validate()?;
        // Options the form ignores are said to have no effect, not dropped in silence.
        if self.d_safe.is_some() && s.score.form != ScoreForm::Constrained {
            eprintln!("note: --d-safe has no effect: it is the constrained form's threshold (--form constrained)");
        }
        if self.lambda.is_some() && s.score.form == ScoreForm::Constrained {
            eprintln!("note: --lambda has no effect: the constrained form maximises ln E_all alone");
        }
        Ok(s)
    }
}

/// The text of the file at `path`.
fn read(path: &std::path::Path) -> activesense::Result<String> {
    std::fs::read_to_string(path).map_err(|source| activesense::Error::Io { path: path.to_path_buf(), source })
}
