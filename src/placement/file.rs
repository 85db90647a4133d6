//! The table file (SPEC 4.6, JSON version 1): nested lists with the shapes
//! of SPEC 4.1, read with field paths (`sensors[1].H[5][2]`) and written
//! back so that a written table reads as the same table, bit for bit.

use super::tables::{TableScore, TableSensor, Tables, check_table_shapes, expect_len};
use crate::error::{Error, Result};
use crate::scenario::parse_json;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TableFile {
    version: u32,
    kind: String,
    n: usize,
    objects: Vec<ObjectFile>,
    sensors: Vec<SensorFile>,
    #[serde(default)]
    score: TableScore,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    covariance: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorFile {
    m: usize,
    visible: Vec<Vec<bool>>,
    #[serde(rename = "H")]
    jacobian: Vec<Vec<Vec<Vec<f64>>>>,
    #[serde(rename = "R")]
    noise: Vec<Vec<Vec<Vec<f64>>>>,
    h: Vec<Vec<Vec<f64>>>,
    #[serde(default)]
    p: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    angular: Option<Vec<bool>>,
    #[serde(default)]
    search: Option<Vec<f64>>,
}

/// A nested list of one of SPEC 4.6's shapes, flattened in row-major order
/// once every level has the length its dimension says.
trait Nested {
    type Leaf: Copy;
    /// Appends the leaves to `out`, checking that each level below this one
    /// has the lengths `dims` (named `names`) under the field path `field`.
    fn flatten_into(&self, field: &str, dims: &[usize], names: &[&str], out: &mut Vec<Self::Leaf>) -> Result<()>;
}

macro_rules! leaf {
    ($t:ty) => {
        impl Nested for $t {
            type Leaf = $t;
            fn flatten_into(&self, _: &str, _: &[usize], _: &[&str], out: &mut Vec<$t>) -> Result<()> {
                out.push(*self);
                Ok(())
            }
        }
    };
}
leaf!(f64);
leaf!(bool);

impl<T: Nested> Nested for Vec<T> {
    type Leaf = T::Leaf;
    fn flatten_into(&self, field: &str, dims: &[usize], names: &[&str], out: &mut Vec<T::Leaf>) -> Result<()> {
        expect_len(field, self.len(), dims[0], &format!("{} entries ({})", dims[0], names[0]))?;
        for (k, v) in self.iter().enumerate() {
            v.flatten_into(&format!("{field}[{k}]"), &dims[1..], &names[1..], out)?;
        }
        Ok(())
    }
}

/// `v` flattened, checked against `dims` (`names` say what each is).
fn flat<T: Nested>(v: &T, field: &str, dims: &[usize], names: &[&str]) -> Result<Vec<T::Leaf>> {
    let mut out = Vec::with_capacity(dims.iter().product());
    v.flatten_into(field, dims, names, &mut out)?;
    Ok(out)
}

/// Parses and checks a table from the text of a table file.
pub fn from_json(text: &str) -> Result<Tables> {
    let file: TableFile = parse_json(text, "")?;
    if file.version != 1 {
        return Err(Error::invalid("version", format!("only version 1 is supported, got {}", file.version)));
    }
    if file.kind != "tables" {
        return Err(Error::invalid("kind", format!("a table file has kind \"tables\", got {:?}", file.kind)));
    }
    let (n, big) = (file.n, file.objects.len());
    let shapes: Vec<(usize, usize)> = file.sensors.iter().map(|s| (s.m, s.visible.len())).collect();
    check_table_shapes(n, big, &shapes)?;
    let covariances = file
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| flat(&o.covariance, &format!("objects[{i}].covariance"), &[n, n], &["n", "n"]))
        .collect::<Result<Vec<_>>>()?;
    let mut sensors = Vec::with_capacity(file.sensors.len());
    for (j, s) in file.sensors.iter().enumerate() {
        let at = |name: &str| format!("sensors[{j}].{name}");
        let (m, c) = (s.m, s.visible.len());
        let (cn, names) = ([c, big], ["candidates", "objects", "m", "n"]);
        sensors.push(TableSensor {
            m,
            candidates: c,
            visible: flat(&s.visible, &at("visible"), &cn, &names)?,
            jacobian: flat(&s.jacobian, &at("H"), &[c, big, m, n], &names)?,
            noise: flat(&s.noise, &at("R"), &[c, big, m, m], &["candidates", "objects", "m", "m"])?,
            measurement: flat(&s.h, &at("h"), &[c, big, m], &names)?,
            weight: s.p.as_ref().map(|p| flat(p, &at("p"), &cn, &names)).transpose()?,
            angular: match &s.angular {
                Some(a) => flat(a, &at("angular"), &[m], &["m"])?,
                None => vec![false; m],
            },
            search: s.search.as_ref().map(|v| flat(v, &at("search"), &[c], &["candidates"])).transpose()?,
        });
    }
    Tables::new(n, covariances, sensors, file.score)
}

/// Whether `text` is a table file (`"kind": "tables"`), read without
/// checking the rest: a scenario has no `kind`.
pub fn is_tables(text: &str) -> bool {
    #[derive(Deserialize)]
    struct Probe {
        #[serde(default)]
        kind: Option<String>,
    }
    serde_json::from_str::<Probe>(text).is_ok_and(|p| p.kind.as_deref() == Some("tables"))
}

/// Reads and checks a table file.
pub fn load(path: impl AsRef<Path>) -> Result<Tables> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    from_json(&text)
}

/// `flat` (row-major, `dims[0] × rest`) as nested lists.
fn nest<T: Copy + Serialize>(flat: &[T], dims: &[usize]) -> serde_json::Value {
    if dims.len() == 1 {
        return serde_json::json!(flat);
    }
    let step = dims[1..].iter().product::<usize>();
    serde_json::Value::Array(flat.chunks(step.max(1)).take(dims[0]).map(|c| nest(c, &dims[1..])).collect())
}

/// The table as the JSON of its file (SPEC 4.6); [`from_json`] of its text
/// gives the same table back, every f64 to the bit.
pub fn to_json(t: &Tables) -> serde_json::Value {
    let (n, big) = (t.n(), t.n_objects());
    let objects: Vec<serde_json::Value> =
        (0..big).map(|i| serde_json::json!({ "covariance": nest(t.covariance(i), &[n, n]) })).collect();
    let sensors: Vec<serde_json::Value> = (0..t.n_sensors())
        .map(|j| {
            let s = t.sensor(j);
            let (m, c) = (s.m, s.candidates);
            let mut v = serde_json::json!({
                "m": m,
                "visible": nest(&s.visible, &[c, big]),
                "H": nest(&s.jacobian, &[c, big, m, n]),
                "R": nest(&s.noise, &[c, big, m, m]),
                "h": nest(&s.measurement, &[c, big, m]),
            });
            if let Some(p) = &s.weight {
                v["p"] = nest(p, &[c, big]);
            }
            if s.angular.iter().any(|&a| a) {
                v["angular"] = serde_json::json!(s.angular);
            }
            if let Some(search) = &s.search {
                v["search"] = serde_json::json!(search);
            }
            v
        })
        .collect();
    serde_json::json!({
        "version": 1,
        "kind": "tables",
        "n": n,
        "objects": objects,
        "sensors": sensors,
        "score": serde_json::to_value(t.score()).expect("serialisable"),
    })
}
