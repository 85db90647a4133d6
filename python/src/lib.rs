//! The native half of the `activesense` Python package (PyO3). The Python
//! half (`python/activesense/__init__.py`) turns paths and dicts into the
//! text given here and the JSON returned into dicts; every function here
//! takes a scenario as a file path or as JSON text, and returns JSON text or
//! numpy arrays.
//!
//! Errors: every `activesense::Error` becomes `ValueError` with the CLI's
//! field-path message. No panic crosses into Python: each entry point runs
//! under `catch_unwind`, and a panic (a bug) becomes `RuntimeError`.

#![forbid(unsafe_code)]

use activesense::progress::Progress;
use activesense::tactile::{Setup, select::Strategy, trial};
use activesense::tracking::runs::RunsSettings;
use activesense::tracking::scorer::Columns;
use activesense::tracking::search::Deadline;
use activesense::tracking::simulate::{Policy, Settings};
use activesense::{BackendChoice, Search};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use rayon::prelude::*;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Runs `f`, turning a library error into `ValueError` and a panic into
/// `RuntimeError`.
fn guarded<T>(f: impl FnOnce() -> activesense::Result<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(PyValueError::new_err(e.to_string())),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(PyRuntimeError::new_err(format!("activesense internal error (a bug; please report it): {what}")))
        }
    }
}

/// The unwinding payload of a native call stopped by Ctrl-C.
struct Interrupted;

/// The progress hook of an [`interruptible`] call: once the caller has seen
/// a signal it unwinds the work from the next `advance` (every search, the
/// closed loop and the tactile trials advance it at least every few
/// milliseconds), with a payload that [`interruptible`] turns back into the
/// signal's exception. `resume_unwind` runs no panic hook: nothing is printed.
struct Interrupt<'a> {
    stop: &'a std::sync::atomic::AtomicBool,
}

impl Progress for Interrupt<'_> {
    fn advance(&self, _: u64) {
        if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
            std::panic::resume_unwind(Box::new(Interrupted));
        }
    }
}

/// Runs `work` on a thread of its own with the GIL released, while this
/// (the main) thread checks for signals every 50 ms: Ctrl-C during a long
/// `plan`, `simulate` or `tactile` raises `KeyboardInterrupt` within a fraction
/// of a second, the work unwinding from its progress hook. Errors and panics
/// are mapped as [`guarded`] maps them.
fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&dyn Progress) -> activesense::Result<T> + Send,
) -> PyResult<T> {
    let stop = std::sync::atomic::AtomicBool::new(false);
    // The worker sets the flag and wakes the waiting thread when it ends.
    let finished = (std::sync::Mutex::new(false), std::sync::Condvar::new());
    let result = std::thread::scope(|scope| {
        let hook = Interrupt { stop: &stop };
        let finished = &finished;
        let handle = scope.spawn(move || {
            let r = catch_unwind(AssertUnwindSafe(|| work(&hook)));
            *finished.0.lock().unwrap_or_else(|p| p.into_inner()) = true;
            finished.1.notify_all();
            r
        });
        loop {
            let done = py.detach(|| {
                let flag = finished.0.lock().unwrap_or_else(|p| p.into_inner());
                let (flag, _) = finished
                    .1
                    .wait_timeout_while(flag, std::time::Duration::from_millis(50), |done| !*done)
                    .unwrap_or_else(|p| p.into_inner());
                *flag
            });
            if done {
                break;
            }
            if let Err(signal) = py.check_signals() {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                let _ = py.detach(|| handle.join());
                return Err(signal);
            }
        }
        Ok(py.detach(|| handle.join()).expect("the work's panics are caught on its thread"))
    })?;
    match result {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(PyValueError::new_err(e.to_string())),
        Err(panic) if panic.is::<Interrupted>() => Err(pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted")),
        Err(panic) => guarded(|| std::panic::resume_unwind(panic)),
    }
}

/// Placements (a search's worst case) up to which a native call runs on
/// the calling thread, with the GIL released, instead of on a thread of its
/// own: a few milliseconds of work at most (the reference backend's far
/// slower placements get a smaller budget), so Ctrl-C still lands well within
/// a second, and a short plan does not pay a thread's start (about 20–40 µs).
const INLINE_PLACEMENTS: u64 = 1 << 20;
const INLINE_REFERENCE_PLACEMENTS: u64 = 1 << 10;

/// Whether `search` on `engine` is short enough to run inline (see
/// [`INLINE_PLACEMENTS`]): its worst-case placement count, without a
/// deadline (a deadline bounds the time, not the count).
fn runs_inline(engine: &activesense::Engine, search: Search, deadline_s: Option<f64>) -> bool {
    if deadline_s.is_some() {
        return false;
    }
    let p = engine.problem();
    let counts: Vec<u64> = (0..p.n_sensors()).map(|j| p.allowed(j).len() as u64).collect();
    let sum = counts.iter().sum::<u64>();
    let work = match search {
        Search::Greedy => sum,
        // Every sweep of every start (one per object, and greedy's).
        Search::Refine => sum
            .saturating_mul(activesense::tracking::search::MAX_REFINE_SWEEPS as u64 + 1)
            .saturating_mul(p.n_objects() as u64 + 1),
        Search::Exhaustive | Search::Exact => {
            counts.iter().try_fold(1u64, |a, &k| a.checked_mul(k)).unwrap_or(u64::MAX)
        }
    };
    let budget = if engine.backend().name() == "reference" { INLINE_REFERENCE_PLACEMENTS } else { INLINE_PLACEMENTS };
    work <= budget
}

/// `serde_json::Value` as the Python object `json.loads` would give.
fn to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::types::{PyDict, PyList};
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => pyo3::types::PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_u64(), n.as_i64()) {
            (Some(u), _) => u.into_pyobject(py)?.into_any(),
            (None, Some(i)) => i.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => PyList::new(py, a.iter().map(|x| to_py(py, x)).collect::<PyResult<Vec<_>>>()?)?.into_any(),
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A scenario or a placement table (SPEC 4.6) from a path or JSON text.
fn tracking_input(source: &str, is_path: bool) -> activesense::Result<activesense::engine::Input> {
    use activesense::engine::Input;
    if is_path { Input::load(source) } else { Input::from_json(source) }
}

fn json_text(v: &serde_json::Value) -> String {
    serde_json::to_string(v).expect("serialisable")
}

/// The deadline of `plan --deadline SECONDS` (`None`: none).
fn deadline(seconds: Option<f64>) -> activesense::Result<Deadline> {
    seconds.map_or(Ok(Deadline::NONE), Deadline::after)
}

/// `plan --json` of a scenario.
#[pyfunction]
#[pyo3(signature = (source, is_path, search, backend, top, deadline_s=None))]
fn plan(
    py: Python<'_>,
    source: &str,
    is_path: bool,
    search: &str,
    backend: &str,
    top: usize,
    deadline_s: Option<f64>,
) -> PyResult<String> {
    interruptible(py, |progress| {
        let until = deadline(deadline_s)?;
        let engine = activesense::Engine::from_input(tracking_input(source, is_path)?, backend.parse()?, progress)?;
        let plan = engine.plan_until(search.parse::<Search>()?, top, until, progress)?;
        Ok(json_text(&plan.to_json()))
    })
}

/// A prepared tracking scenario on one backend.
#[pyclass(module = "activesense._native", name = "Engine", frozen)]
struct Engine {
    inner: activesense::Engine,
}

#[pymethods]
impl Engine {
    #[new]
    #[pyo3(signature = (source, is_path, backend))]
    fn new(py: Python<'_>, source: &str, is_path: bool, backend: &str) -> PyResult<Engine> {
        // Building the tables can take seconds (a large search target):
        // [`interruptible`], so that Ctrl-C reaches it.
        interruptible(py, |progress| {
            let choice: BackendChoice = backend.parse()?;
            Ok(Engine { inner: activesense::Engine::from_input(tracking_input(source, is_path)?, choice, progress)? })
        })
    }

    /// `plan --json` on this engine, as the dict `json.loads` would give.
    /// A short search runs on the calling thread ([`runs_inline`]), a long
    /// one [`interruptible`].
    #[pyo3(signature = (search, top, deadline_s=None))]
    fn plan<'py>(
        &self,
        py: Python<'py>,
        search: &str,
        top: usize,
        deadline_s: Option<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let search: Search = guarded(|| search.parse())?;
        let work = |progress: &dyn Progress| -> activesense::Result<serde_json::Value> {
            let until = deadline(deadline_s)?;
            Ok(self.inner.plan_until(search, top, until, progress)?.to_json())
        };
        let plan = if runs_inline(&self.inner, search, deadline_s) {
            py.detach(|| guarded(|| work(&activesense::progress::NoProgress)))?
        } else {
            interruptible(py, work)?
        };
        to_py(py, &plan)
    }

    /// The engine's scenario as JSON text (what `Engine.__reduce__` pickles).
    fn scenario_json(&self) -> String {
        self.inner.problem().input_json().to_string()
    }

    /// The backend's name and description.
    fn backend(&self) -> (String, String) {
        (self.inner.backend().name().to_string(), self.inner.backend().describe())
    }

    /// Why `auto` fell back to cpu, if it did.
    fn fallback(&self) -> Option<String> {
        self.inner.fallback().map(str::to_string)
    }

    /// Candidates per sensor.
    fn candidate_counts(&self) -> Vec<usize> {
        self.inner.problem().candidate_counts()
    }

    /// The scores `I` of an `(n, M)` array of candidate indices (uint32
    /// C-contiguous arrays are read in place; other integer arrays are
    /// converted, checking the range), and with `components` also `ln E_all`
    /// and `E_a`, each as an `(n,)` array written once and handed to numpy
    /// without a copy. The GIL is released while scoring.
    #[pyo3(signature = (placements, components=false))]
    fn score_batch<'py>(
        &self,
        py: Python<'py>,
        placements: &Bound<'py, PyAny>,
        components: bool,
    ) -> PyResult<Vec<Bound<'py, PyArray1<f64>>>> {
        let m = self.inner.problem().n_sensors();
        let ncols = if components { 3 } else { 1 };
        // Scores the `n` rows that `rows(lo, hi, buf)` narrows into `buf`,
        // CHUNK_ROWS at a time (a buffer that stays in cache: no 8-byte copy
        // of the whole batch, whose fresh pages cost more than the scoring),
        // the chunks in parallel, each narrowed by the thread that scores
        // it. Without `rows`, `flat` is read in place.
        let score = |n: usize, flat: Option<&[u32]>, rows: &Rows<'_>| {
            let mut cols = vec![vec![0.0; n]; ncols];
            py.detach(|| -> PyResult<()> {
                let (score, rest) = cols.split_first_mut().expect("one column at least");
                let (ln_e_all, e_assoc) = match rest {
                    [l, a] => (Some(&mut l[..]), Some(&mut a[..])),
                    _ => (None, None),
                };
                let mut out = Columns { score, ln_e_all, e_assoc };
                if let Some(indices) = flat {
                    return guarded(|| self.inner.score_into(m, indices, out));
                }
                // The error of the first chunk that has one, as one pass in order would report it.
                let failed = out
                    .chunks_mut(CHUNK_ROWS)
                    .into_par_iter()
                    .enumerate()
                    .map_init(Vec::new, |buf, (i, out)| {
                        let lo = i * CHUNK_ROWS;
                        buf.clear();
                        rows(lo, lo + out.score.len(), buf)
                            .and_then(|()| guarded(|| self.inner.score_into(m, buf, out).map_err(|e| offset(e, lo))))
                            .map_err(|e| (i, e))
                    })
                    .filter_map(|r| r.err())
                    .min_by_key(|(i, _)| *i);
                failed.map_or(Ok(()), |(_, e)| Err(e))
            })?;
            Ok::<_, PyErr>(cols)
        };
        let cols = if let Ok(a) = placements.extract::<PyReadonlyArray2<'py, u32>>() {
            check_width(a.shape(), m, components)?;
            let n = a.shape()[0];
            // Row-major memory is read in place; `as_slice` alone would also
            // take a Fortran-ordered array, in column order.
            match a.as_slice() {
                Ok(flat) if a.is_c_contiguous() => score(n, Some(flat), &|_, _, _| Ok(()))?,
                _ => {
                    let view = a.as_array();
                    score(n, None, &|lo, hi, buf| {
                        buf.extend(view.rows().into_iter().skip(lo).take(hi - lo).flatten().copied());
                        Ok(())
                    })?
                }
            }
        } else if let Ok(a) = placements.extract::<PyReadonlyArray2<'py, i64>>() {
            check_width(a.shape(), m, components)?;
            let n = a.shape()[0];
            match a.as_slice() {
                Ok(x) if a.is_c_contiguous() => score(n, None, &|lo, hi, buf| to_indices(&x[lo * m..hi * m], buf))?,
                _ => {
                    let view = a.as_array();
                    score(n, None, &|lo, hi, buf| {
                        let rows: Vec<i64> =
                            view.rows().into_iter().skip(lo).take(hi - lo).flatten().copied().collect();
                        to_indices(&rows, buf)
                    })?
                }
            }
        } else if let Ok(a) = placements.extract::<PyReadonlyArray2<'py, i32>>() {
            check_width(a.shape(), m, components)?;
            let (n, view) = (a.shape()[0], a.as_array());
            score(n, None, &|lo, hi, buf| {
                let rows: Vec<i64> =
                    view.rows().into_iter().skip(lo).take(hi - lo).flatten().map(|&x| x as i64).collect();
                to_indices(&rows, buf)
            })?
        } else {
            return Err(PyValueError::new_err(
                "placements: expected a 2-D integer ndarray (uint32, int64 or int32) of shape (n, M)",
            ));
        };
        Ok(cols.into_iter().map(|c| c.into_pyarray(py)).collect())
    }

    /// The `(C, 3)` joint vectors of `sensor`'s candidates.
    fn candidates<'py>(&self, py: Python<'py>, sensor: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let m = self.inner.problem().n_sensors();
        if sensor >= m {
            return Err(PyValueError::new_err(format!(
                "sensor: {sensor} is out of range (the scenario has {m} sensors)"
            )));
        }
        if self.inner.problem().scenario().is_none() {
            return Err(PyValueError::new_err(
                "candidates: a placement table's candidates are indices, with no joints",
            ));
        }
        let rows: Vec<Vec<f64>> =
            self.inner.problem().sensor(sensor).candidates.iter().map(|c| c.joints.to_vec()).collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The candidate indices `sensor` may take (SPEC 1.7: its association-safe
    /// ones under the constrained form, or all), sorted.
    fn allowed<'py>(&self, py: Python<'py>, sensor: usize) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let m = self.inner.problem().n_sensors();
        if sensor >= m {
            return Err(PyValueError::new_err(format!(
                "sensor: {sensor} is out of range (the scenario has {m} sensors)"
            )));
        }
        Ok(self.inner.problem().allowed(sensor).to_vec().into_pyarray(py))
    }
}

fn check_width(shape: &[usize], m: usize, components: bool) -> PyResult<()> {
    if shape[1] != m {
        return Err(PyValueError::new_err(format!(
            "placements: shape ({}, {}) but the scenario has {m} sensors; expected (n, {m})",
            shape[0], shape[1]
        )));
    }
    // What scoring allocates: a row-major copy of the indices (when the
    // array is not one already) and the columns. A broadcast array of 10⁹
    // rows holds no memory of its own but would need that much.
    let per_row = 4 * m as u64 + if components { 24 } else { 8 };
    let bytes = (shape[0] as u64).saturating_mul(per_row);
    if bytes > activesense::output::MAX_KEPT_BYTES {
        return Err(PyValueError::new_err(format!(
            "placements: {} rows would need {:.1} GiB to score, more than the {} GiB allowed; score them in chunks \
             of at most {} rows",
            shape[0],
            bytes as f64 / (1u64 << 30) as f64,
            activesense::output::MAX_KEPT_BYTES >> 30,
            activesense::output::MAX_KEPT_BYTES / per_row
        )));
    }
    Ok(())
}

/// What narrows rows `lo..hi` of a batch into candidate indices.
type Rows<'a> = dyn Fn(usize, usize, &mut Vec<u32>) -> PyResult<()> + Sync + 'a;

/// Rows narrowed and scored at a time by `Engine.score_batch` when they
/// must be converted.
const CHUNK_ROWS: usize = 1 << 15;

/// `e` of a chunk starting at row `lo`, its placement index made the batch's.
fn offset(e: activesense::Error, lo: usize) -> activesense::Error {
    match e {
        activesense::Error::Placement { index, message } => {
            activesense::Error::Placement { index: index + lo, message }
        }
        e => e,
    }
}

/// Candidate indices narrowed to `u32` into `out`, rejecting what does not
/// fit, in one pass that narrows and checks together (a negative index is
/// past `u32::MAX` as a `u64`).
fn to_indices(values: &[i64], out: &mut Vec<u32>) -> PyResult<()> {
    let mut bad = false;
    out.extend(values.iter().map(|&x| {
        bad |= x as u64 > u32::MAX as u64;
        x as u32
    }));
    if bad {
        let bad = values.iter().find(|&&x| x as u64 > u32::MAX as u64).expect("an index out of range");
        return Err(PyValueError::new_err(format!("placements: candidate index {bad} is out of range")));
    }
    Ok(())
}

/// `simulate --json` (without the output files).
#[pyfunction]
#[pyo3(signature = (source, is_path, policy, runs, steps, seed, backend, association, reacquire, miss_steps, coverage_radius, gospa_cutoff))]
#[allow(clippy::too_many_arguments)]
fn simulate(
    py: Python<'_>,
    source: &str,
    is_path: bool,
    policy: &str,
    runs: usize,
    steps: usize,
    seed: u64,
    backend: &str,
    association: &str,
    reacquire: bool,
    miss_steps: u32,
    coverage_radius: f64,
    gospa_cutoff: f64,
) -> PyResult<String> {
    interruptible(py, |progress| {
        // A placement table is read as one (its error says simulate needs a
        // scenario), not as a scenario with an unknown field `kind`.
        let input = tracking_input(source, is_path)?;
        let policies = if policy == "all" { Policy::ALL.to_vec() } else { vec![policy.parse()?] };
        let engine = activesense::Engine::from_input(input, backend.parse()?, progress)?;
        let association = association.parse()?;
        let loop_settings = Settings {
            steps,
            association,
            reacquire: activesense::tracking::simulate::Reacquire {
                enabled: reacquire,
                miss_steps,
                ..Default::default()
            },
            coverage_radius,
            gospa_cutoff,
            ..Settings::default()
        };
        loop_settings.validate()?;
        let settings = RunsSettings { policies, runs, seed, loop_settings };
        let report = engine.simulate(&settings, progress, None)?;
        Ok(json_text(&report.to_json(&settings)))
    })
}

/// `tactile --json` (without the output files). A scenario given as text
/// carries its model inline or gets it as `model_json`.
#[pyfunction]
#[pyo3(signature = (source, is_path, model_json, contacts, strategy, trials, seed, backend))]
#[allow(clippy::too_many_arguments)]
fn tactile(
    py: Python<'_>,
    source: &str,
    is_path: bool,
    model_json: &str,
    contacts: usize,
    strategy: &str,
    trials: usize,
    seed: u64,
    backend: &str,
) -> PyResult<String> {
    interruptible(py, |progress| {
        let setup = if is_path { Setup::load(source)? } else { Setup::from_parts(source, model_json)? };
        let strategies = if strategy == "all" { Strategy::ALL.to_vec() } else { vec![strategy.parse()?] };
        let settings = trial::TrialSettings { contacts, strategies, trials, seed };
        let engine = activesense::TactileEngine::new(setup, backend.parse()?)?;
        let start = std::time::Instant::now();
        let report = engine.trials_with(&settings, progress, &mut |_| Ok(()))?;
        let seconds = start.elapsed().as_secs_f64();
        Ok(json_text(&report.to_json(engine.setup(), &settings, engine.backend_name(), seconds)))
    })
}

/// `devices --json`: the GPU adapters wgpu sees.
#[pyfunction]
fn devices(py: Python<'_>) -> PyResult<String> {
    py.detach(|| guarded(|| Ok(serde_json::to_string(&activesense::engine::adapters()).expect("serialisable"))))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(tactile, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_class::<Engine>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // What the build targeted: a portable wheel is built for x86-64-v2, so
    // without AVX (the tests check it).
    m.add("_built_with_avx", cfg!(target_feature = "avx"))?;
    Ok(())
}
