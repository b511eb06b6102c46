//! Reading request bodies: a size-limited JSON extractor and the parsing of
//! tracks, vehicles and options with errors that name the field at fault.

use super::error::ApiError;
use super::job::JobSpec;
use super::AppState;
use crate::optimize::{Arm, Comparison, ComparisonError, Method, OptimizeError, OptimizeOptions};
use crate::track::{Track, TrackError, TrackSpec};
use crate::vehicle::Vehicle;
use axum::extract::{FromRequest, Request};
use futures::StreamExt;
use serde::de::DeserializeOwned;
use serde_json::{json, Map, Value};
use std::sync::Arc;

/// How many times the body limit an oversized body is read before the 413.
const DRAIN_FACTOR: usize = 4;

/// A JSON body of at most the server's `--max-body-bytes`, parsed as a
/// `serde_json::Value` (400 when it is not JSON, 413 when it is too large,
/// 415 when it is declared as something else than JSON, 408 when it does
/// not arrive within the body timeout).
pub struct JsonBody(pub Value);

/// Whether a `Content-Type` declares JSON (`application/json`, `*/*+json`).
fn is_json(content_type: &str) -> bool {
    let media = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    media == "application/json" || (media.contains('/') && media.ends_with("+json"))
}

impl FromRequest<Arc<AppState>> for JsonBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &Arc<AppState>) -> Result<Self, ApiError> {
        if let Some(ct) = req.headers().get(axum::http::header::CONTENT_TYPE) {
            let ct = ct.to_str().unwrap_or("");
            if !is_json(ct) {
                return Err(ApiError::UnsupportedMediaType(format!(
                    "the body must be `application/json`, not `{ct}`"
                )));
            }
        }
        let timeout = state.config.body_timeout;
        tokio::time::timeout(timeout, read_json(req, state.config.max_body_bytes))
            .await
            .map_err(|_| ApiError::BodyTimeout(timeout.as_secs().max(1)))?
    }
}

async fn read_json(req: Request, limit: usize) -> Result<JsonBody, ApiError> {
    let declared = req
        .headers()
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    let mut stream = req.into_body().into_data_stream();
    // An oversized body is read on (and dropped) up to a bound before the
    // 413 goes out: a client still writing its body would otherwise see
    // the connection reset instead of the answer.
    let drain_bound = limit.saturating_mul(DRAIN_FACTOR) as u64;
    if declared.is_some_and(|n| n > limit as u64) {
        if declared.is_some_and(|n| n <= drain_bound) {
            while let Some(Ok(_)) = stream.next().await {}
        }
        return Err(ApiError::PayloadTooLarge(limit));
    }
    let mut bytes = Vec::new();
    while let Some(chunk) = stream.next().await {
        let chunk = chunk.map_err(|e| ApiError::MalformedJson(e.to_string()))?;
        if bytes.len() + chunk.len() > limit {
            let mut seen = (bytes.len() + chunk.len()) as u64;
            while let Some(Ok(c)) = stream.next().await {
                seen += c.len() as u64;
                if seen > drain_bound {
                    break;
                }
            }
            return Err(ApiError::PayloadTooLarge(limit));
        }
        bytes.extend_from_slice(&chunk);
    }
    serde_json::from_slice(&bytes)
        .map(JsonBody)
        .map_err(|e| ApiError::MalformedJson(e.to_string()))
}

/// Ranges of the physical quantities the solver is known to handle: a
/// value outside is a mistake of units or a typo, refused naming the field.
pub mod ranges {
    /// Vehicle mass (kg): a 1:43 car to a truck.
    pub const MASS_KG: (f64, f64) = (1e-3, 1e5);
    /// Centre of gravity to an axle (m).
    pub const AXLE_M: (f64, f64) = (1e-3, 100.0);
    /// Friction coefficient.
    pub const MU: (f64, f64) = (1e-2, 10.0);
    /// Gravitational acceleration (m/s^2).
    pub const G_MPS2: (f64, f64) = (0.1, 100.0);
    /// Top speed (m/s).
    pub const SPEED_MPS: (f64, f64) = (1e-2, 1e3);
    /// Drag and lift coefficients times area (m^2).
    pub const AERO_M2: (f64, f64) = (1e-4, 100.0);
    /// Air density (kg/m^3).
    pub const RHO_KGPM3: (f64, f64) = (1e-2, 100.0);
    /// Engine and brake forces (N).
    pub const FORCE_N: (f64, f64) = (1e-3, 1e7);
    /// Engine power (W).
    pub const POWER_W: (f64, f64) = (1e-3, 1e9);
    /// Largest magnitude of a coordinate (m): UTM northings fit.
    pub const COORDINATE_M: f64 = 1e7;
    /// Track width, and a half-width of `widths` (m); the margin of a job is
    /// at most the largest width.
    pub const WIDTH_M: (f64, f64) = (1e-3, 1e3);
}

fn in_range(field: &str, value: f64, (lo, hi): (f64, f64), unit: &str) -> Result<(), ApiError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ApiError::invalid(
            field,
            format!("must be between {lo} and {hi}{unit}, got {value}"),
        ))
    }
}

/// Refuses a vehicle whose quantities lie outside [`ranges`].
fn check_vehicle_ranges(v: &Vehicle, field: &str) -> Result<(), ApiError> {
    in_range(&join(field, "mass"), v.mass, ranges::MASS_KG, " kg")?;
    in_range(&join(field, "lf"), v.lf, ranges::AXLE_M, " m")?;
    in_range(&join(field, "lr"), v.lr, ranges::AXLE_M, " m")?;
    in_range(&join(field, "mu"), v.mu, ranges::MU, "")?;
    in_range(&join(field, "g"), v.g, ranges::G_MPS2, " m/s^2")?;
    let optional = [
        ("mu_long", v.mu_long, ranges::MU, ""),
        ("mu_lat", v.mu_lat, ranges::MU, ""),
        ("v_max", v.v_max, ranges::SPEED_MPS, " m/s"),
        ("c_d_a", v.c_d_a, ranges::AERO_M2, " m^2"),
        ("c_l_a", v.c_l_a, ranges::AERO_M2, " m^2"),
        ("rho", v.rho, ranges::RHO_KGPM3, " kg/m^3"),
        ("drive_force_max", v.drive_force_max, ranges::FORCE_N, " N"),
        ("brake_force_max", v.brake_force_max, ranges::FORCE_N, " N"),
        ("power_max", v.power_max, ranges::POWER_W, " W"),
        ("width", v.width, ranges::WIDTH_M, " m"),
    ];
    for (name, value, range, unit) in optional {
        if let Some(x) = value {
            in_range(&join(field, name), x, range, unit)?;
        }
    }
    Ok(())
}

/// Refuses points with a coordinate beyond [`ranges::COORDINATE_M`].
pub fn check_points(points: &[[f64; 2]], field: &str) -> Result<(), ApiError> {
    let c = ranges::COORDINATE_M;
    for (i, p) in points.iter().enumerate() {
        for (k, v) in p.iter().enumerate() {
            if v.is_finite() && v.abs() > c {
                return Err(ApiError::invalid(
                    format!("{field}[{i}][{k}]"),
                    format!("coordinates must be within ±{c} m, got {v}"),
                ));
            }
        }
    }
    Ok(())
}

/// Refuses an inline track with coordinates or widths outside [`ranges`].
fn check_track_ranges(spec: &TrackSpec, field: &str) -> Result<(), ApiError> {
    check_points(&spec.center_line, &join(field, "center_line"))?;
    if let Some(w) = spec.width {
        in_range(&join(field, "width"), w, ranges::WIDTH_M, " m")?;
    }
    for (i, lr) in spec.widths.iter().flatten().enumerate() {
        for (k, w) in lr.iter().enumerate() {
            if w.is_finite() && *w > 0.0 {
                in_range(
                    &format!("{}[{i}][{k}]", join(field, "widths")),
                    *w,
                    ranges::WIDTH_M,
                    " m",
                )?;
            }
        }
    }
    Ok(())
}

/// Joins a field prefix and a sub-path: `track` + `center_line[2]`.
fn join(prefix: &str, path: &str) -> String {
    match (prefix, path) {
        (p, "" | ".") => p.to_string(),
        ("", q) => q.to_string(),
        (p, q) if q.starts_with('[') => format!("{p}{q}"),
        (p, q) => format!("{p}.{q}"),
    }
}

/// The name between the first pair of backticks of a serde message
/// (`unknown field `foo``, `missing field `bar``).
fn quoted(message: &str) -> Option<&str> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    Some(&message[start..start + len])
}

/// Deserialises `value` into `T`; an error names the field by its JSON path
/// below `prefix`.
pub fn parse_at<T: DeserializeOwned>(value: Value, prefix: &str) -> Result<T, ApiError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let message = e.inner().to_string();
        let mut field = join(prefix, &e.path().to_string());
        if message.starts_with("unknown field") || message.starts_with("missing field") {
            // serde_path_to_error puts an unknown key in the path already,
            // a missing one not.
            if let Some(name) = quoted(&message) {
                if !field.ends_with(name) {
                    field = join(&field, name);
                }
            }
        }
        ApiError::invalid(field, message)
    })
}

/// Checks that `obj` has only the `allowed` keys (unknown ones are a 422 naming the key).
pub fn only_keys(obj: &Map<String, Value>, allowed: &[&str], prefix: &str) -> Result<(), ApiError> {
    match obj.keys().find(|k| !allowed.contains(&k.as_str())) {
        Some(k) => Err(ApiError::invalid(
            join(prefix, k),
            format!(
                "unknown field `{k}`, expected one of {}",
                allowed.join(", ")
            ),
        )),
        None => Ok(()),
    }
}

/// A track of a request at `field` (a built-in name or an inline object), refused past
/// [`MAX_TRACK_POINTS`] center line points (422 naming `center_line`).
pub fn resolve_track(value: &Value, field: &str) -> Result<(Track, Value), ApiError> {
    let points = value
        .get("center_line")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    if points > MAX_TRACK_POINTS {
        return Err(ApiError::invalid(
            join(field, "center_line"),
            format!(
                "{points} points; this server takes at most {MAX_TRACK_POINTS} (a real circuit has about 1,000)"
            ),
        ));
    }
    resolve_any_track(value, field)
}

/// A track given as a built-in name or an inline object at `field`; returns
/// it with the form to store (the canonical name, or the object).
fn resolve_any_track(value: &Value, field: &str) -> Result<(Track, Value), ApiError> {
    match value {
        Value::String(name) => Track::builtin(name)
            .map(|t| {
                let name = t.name.clone();
                (t, Value::String(name))
            })
            .ok_or_else(|| ApiError::invalid(field, TrackError::Unknown(name.clone()).to_string())),
        Value::Object(obj) if obj.contains_key("csv") => {
            // A track file's text, read by the CLI's reader; stored as the
            // track object it makes.
            only_keys(obj, &["name", "csv"], field)?;
            let text = obj["csv"].as_str().ok_or_else(|| {
                ApiError::invalid(join(field, "csv"), "expected the text of a track CSV")
            })?;
            let name = match obj.get("name") {
                None | Some(Value::Null) => "uploaded",
                Some(Value::String(n)) => n.as_str(),
                Some(_) => return Err(ApiError::invalid(join(field, "name"), "expected a string")),
            };
            let track = Track::from_csv_str(name, text).map_err(|e| {
                ApiError::invalid(join(field, "csv"), format!("invalid track: {e}"))
            })?;
            let spec = TrackSpec {
                name: track.name.clone(),
                closed: None,
                center_line: track.center_line.clone(),
                width: None,
                widths: Some(
                    track
                        .width_left
                        .iter()
                        .zip(&track.width_right)
                        .map(|(l, r)| [*l, *r])
                        .collect(),
                ),
                nodes: Vec::new(),
                scale: None,
                source: String::new(),
                vehicle: None,
            };
            let stored = json!(spec);
            resolve_track(&stored, field)
        }
        Value::Object(_) => {
            let spec: TrackSpec = parse_at(value.clone(), field)?;
            check_track_ranges(&spec, field)?;
            let stored = serde_json::to_value(&spec).map_err(ApiError::internal)?;
            let track = Track::try_from(spec).map_err(|e| {
                ApiError::invalid(join(field, &e.field()), format!("invalid track: {e}"))
            })?;
            Ok((track, stored))
        }
        _ => Err(ApiError::invalid(
            field,
            "expected a built-in track name or a track object",
        )),
    }
}

/// Most center line points an inline track may have: 8 times the largest
/// circuit shipped (about 1,200), a 5 km track at 0.5 m. Past it the work
/// of a job's geometry, plots and checks is not worth its time.
pub const MAX_TRACK_POINTS: usize = 10_000;

/// A vehicle given as a preset name or an inline object at `field`.
pub fn resolve_vehicle(value: &Value, field: &str) -> Result<Vehicle, ApiError> {
    match value {
        Value::String(name) => {
            Vehicle::named(name).map_err(|e| ApiError::invalid(field, e.to_string()))
        }
        Value::Object(_) => {
            let v: Vehicle = parse_at(value.clone(), field)?;
            v.validate()
                .map_err(|e| ApiError::invalid(join(field, e.field), e.to_string()))?;
            check_vehicle_ranges(&v, field)?;
            Ok(v)
        }
        _ => Err(ApiError::invalid(
            field,
            "expected a built-in vehicle name or a vehicle object",
        )),
    }
}

/// Takes `trials` out of a job's options and with the body's `arms` makes
/// the comparison: a comparison job when `trials` is there (arms without
/// trials are refused; trials without arms run the base options over the
/// seeds, as one arm).
fn comparison_of(
    options: &mut Map<String, Value>,
    arms: Option<&Value>,
) -> Result<Option<Comparison>, ApiError> {
    let arms = arms.filter(|a| !a.is_null()).cloned();
    let Some(trials) = options.remove("trials").filter(|t| !t.is_null()) else {
        return match arms {
            None => Ok(None),
            Some(_) => Err(ApiError::invalid(
                "options.trials",
                "missing: `arms` are compared over `options.trials` seeds; give both",
            )),
        };
    };
    let trials: usize = parse_at(trials, "options.trials")?;
    let arms: Vec<Arm> = match arms {
        None => vec![Arm {
            name: None,
            options: Map::new(),
        }],
        Some(a) => parse_at(a, "arms")?,
    };
    Ok(Some(Comparison { trials, arms }))
}

/// Checks one run's options (`field`: where they are, `options` or an
/// arm's) against the server's limit and everything the search itself checks,
/// before the job is queued.
fn check_run(
    track: &Track,
    vehicle: &Vehicle,
    options: &OptimizeOptions,
    field: &str,
    max_evaluations: usize,
) -> Result<(), ApiError> {
    let at = |name: &str| format!("{field}.{name}");
    in_range(
        &at("margin_m"),
        options.margin_m,
        (0.0, ranges::WIDTH_M.1),
        " m",
    )?;
    let total = options.evaluation_budget();
    if total > max_evaluations {
        return Err(ApiError::invalid(
            at("iterations"),
            format!(
                "the run's {total} evaluations exceed this server's limit of {max_evaluations} per job"
            ),
        ));
    }
    crate::optimize::check(track, vehicle, options).map_err(|e| match e {
        OptimizeError::Options(o) => ApiError::invalid(at(o.field), o.to_string()),
        OptimizeError::Vehicle(v) => ApiError::invalid(join("vehicle", v.field), v.to_string()),
        OptimizeError::Offset(e @ crate::offset::OffsetError::TooNarrow { .. }) => {
            ApiError::invalid(at("margin_m"), e.to_string())
        }
        other => {
            let field = if options.nodes.is_some() {
                at("nodes")
            } else {
                "track.nodes".to_string()
            };
            ApiError::invalid(field, other.to_string())
        }
    })
}

impl JobSpec {
    /// Parses and validates a `POST /v1/jobs` body against the server's limit
    /// on evaluations per job.
    pub fn from_body(body: Value, max_evaluations: usize) -> Result<JobSpec, ApiError> {
        let Value::Object(obj) = body else {
            return Err(ApiError::invalid(
                "",
                "the body must be a JSON object {track, vehicle, options}",
            ));
        };
        only_keys(&obj, &["track", "vehicle", "options", "arms"], "")?;
        let missing = |f: &str| ApiError::invalid(f, format!("missing field `{f}`"));
        let (track, track_ref) =
            resolve_track(obj.get("track").ok_or_else(|| missing("track"))?, "track")?;
        let vehicle = resolve_vehicle(
            obj.get("vehicle").ok_or_else(|| missing("vehicle"))?,
            "vehicle",
        )?;
        let mut options = match obj.get("options") {
            None | Some(Value::Null) => Map::new(),
            Some(Value::Object(o)) => o.clone(),
            Some(_) => return Err(ApiError::invalid("options", "expected an object")),
        };
        let comparison = comparison_of(&mut options, obj.get("arms"))?;
        let given_method = options.get("method").is_some_and(|m| !m.is_null());
        if options.contains_key("margin_source") {
            return Err(ApiError::invalid(
                "options.margin_source",
                "is set by the server: give `margin_m`, or a vehicle `width` and no `margin_m`",
            ));
        }
        let given_margin = options.get("margin_m").is_some_and(|m| !m.is_null());
        let options: OptimizeOptions = parse_at(Value::Object(options), "options")?;
        // Without a margin, the whole car stays on the track.
        let options = if given_margin {
            options
        } else {
            options.margin_for(&vehicle)
        };
        let options = match &comparison {
            // A comparison compares Bayesian optimisations unless told
            // otherwise (as the CLI's --trials); its arms change the
            // unresolved base, as the CLI's do.
            Some(_) if !given_method => OptimizeOptions {
                method: Method::Bo,
                ..options
            },
            Some(_) => options,
            None => options.resolved(),
        };
        options
            .validate()
            .map_err(|e| ApiError::invalid(join("options", e.field), e.to_string()))?;
        let runs = match &comparison {
            None => vec![("options".to_string(), options.clone())],
            Some(c) => {
                // `trials` is an option; the arms are the body's.
                let refused = |e: ComparisonError| {
                    let field = if e.field.starts_with("arms") {
                        e.field
                    } else {
                        join("options", &e.field)
                    };
                    ApiError::invalid(field, e.message)
                };
                c.validate(&options).map_err(refused)?;
                (0..c.arms.len())
                    .map(|i| {
                        let o = c.arm_options(&options, i).map_err(refused)?;
                        Ok((format!("arms[{i}].options"), o))
                    })
                    .collect::<Result<Vec<_>, ApiError>>()?
            }
        };
        for (arm, o) in &runs {
            check_run(&track, &vehicle, o, arm, max_evaluations)?;
        }
        Ok(JobSpec {
            track,
            track_ref,
            vehicle,
            options,
            comparison,
        })
    }

    /// Evaluations the job makes at most: its run's budget, or the sum over
    /// a comparison's runs.
    pub fn evaluation_budget(&self) -> usize {
        match &self.comparison {
            None => self.options.evaluation_budget(),
            Some(c) => c
                .runs(&self.options)
                .map(|runs| runs.iter().map(|r| r.options.evaluation_budget()).sum())
                .unwrap_or(0),
        }
    }

    /// The form stored in the database.
    pub fn to_stored(&self) -> String {
        let mut v =
            json!({"track": self.track_ref, "vehicle": self.vehicle, "options": self.options});
        if let Some(c) = &self.comparison {
            v["comparison"] = json!(c);
        }
        v.to_string()
    }

    /// Reads the stored form back.
    pub fn from_stored(text: &str) -> Result<JobSpec, String> {
        let v: Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
        // Without the size cap: a job stored before it still runs.
        let (track, track_ref) =
            resolve_any_track(&v["track"], "track").map_err(|e| e.to_string())?;
        let vehicle = resolve_vehicle(&v["vehicle"], "vehicle").map_err(|e| e.to_string())?;
        let options: OptimizeOptions =
            serde_json::from_value(v["options"].clone()).map_err(|e| e.to_string())?;
        let comparison = match v.get("comparison") {
            None | Some(Value::Null) => None,
            Some(c) => Some(serde_json::from_value(c.clone()).map_err(|e| e.to_string())?),
        };
        Ok(JobSpec {
            track,
            track_ref,
            vehicle,
            options,
            comparison,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(body: Value) -> String {
        match JobSpec::from_body(body, 1000) {
            Err(ApiError::Invalid { field, .. }) => field,
            other => panic!("expected a 422, got {other:?}"),
        }
    }

    #[test]
    fn errors_name_the_field_by_its_json_path() {
        assert_eq!(
            field_of(json!({"track": "UCB", "vehicle": "f110", "options": {"initial": "x"}})),
            "options.initial"
        );
        assert_eq!(
            field_of(json!({"track": "UCB", "vehicle": "f110", "options": {"bogus": 1}})),
            "options.bogus"
        );
        assert_eq!(
            field_of(json!({"track": "UCB", "vehicle": {"mass": 1, "lf": 0.1}})),
            "vehicle.lr"
        );
        assert_eq!(
            field_of(
                json!({"track": {"center_line": [[0, 0], [1, 0], [1, "a"], [0, 1]], "width": 1},
                "vehicle": "f110"})
            ),
            "track.center_line[2][1]"
        );
        assert_eq!(field_of(json!({"vehicle": "f110"})), "track");
        assert_eq!(
            field_of(
                json!({"track": "UCB", "vehicle": {"mass": 1, "lf": 0.1, "lr": 0.1, "power_max": -5}})
            ),
            "vehicle.power_max"
        );
        assert_eq!(
            field_of(
                json!({"track": "UCB", "vehicle": {"mass": 1, "lf": 0.1, "lr": 0.1, "v_max": 1e6}})
            ),
            "vehicle.v_max"
        );
        assert_eq!(
            field_of(
                json!({"track": "UCB", "vehicle": {"mass": 1, "lf": 0.1, "lr": 0.1, "Fmax": 3}})
            ),
            "vehicle.Fmax"
        );
    }

    #[test]
    fn a_stored_job_reads_back_the_same() {
        let spec = JobSpec::from_body(
            json!({"track": "ucb", "vehicle": "F110", "options": {"seed": 7, "initial": 3}}),
            1000,
        )
        .expect("valid");
        let back = JobSpec::from_stored(&spec.to_stored()).expect("stored");
        assert_eq!(back.track, spec.track);
        assert_eq!(back.options, spec.options);
        assert_eq!(back.vehicle, spec.vehicle);
    }
}
