//! JSON records: versioned reading and atomic writing.

use std::fs;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::{RecordError, SCHEMA_VERSION};

/// A record stored as one JSON object with a `schema_version` field.
pub trait JsonRecord: Serialize + DeserializeOwned {}

/// Reads the record at `path`: the file must exist, carry `schema_version` =
/// [`SCHEMA_VERSION`] and have every required field.
pub fn read_json<T: JsonRecord>(path: &Path) -> Result<T, RecordError> {
    let text = fs::read_to_string(path).map_err(|e| RecordError::io(path, e))?;
    parse_json(path, &text)
}

/// As [`read_json`], but a missing file is `Ok(None)` (a run in progress, a stage not run).
pub fn read_json_optional<T: JsonRecord>(path: &Path) -> Result<Option<T>, RecordError> {
    match fs::read_to_string(path) {
        Ok(text) => parse_json(path, &text).map(Some),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(RecordError::io(path, e)),
    }
}

/// Parses `text` as the record that is (or will be) stored at `path`, with the checks of
/// [`read_json`]: `schema_version` = [`SCHEMA_VERSION`], every required field present, no unknown
/// field, every value of its field's type. The error names `path` and the field (as a dotted
/// path, e.g. `settings.lr`). Writers of other languages hand their JSON text through this before
/// [`write_json_atomic`], so that what they write is the record and nothing else.
pub fn parse_json<T: JsonRecord>(path: &Path, text: &str) -> Result<T, RecordError> {
    let invalid = |message: String| RecordError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| invalid(e.to_string()))?;
    let found = value.get("schema_version").map(|v| v.as_u64());
    match found {
        Some(Some(v)) if v == u64::from(SCHEMA_VERSION) => {}
        other => {
            return Err(RecordError::Version {
                path: path.to_path_buf(),
                found: other.flatten(),
                expected: SCHEMA_VERSION,
            })
        }
    }
    // serde alone names a missing or unknown field but not one of the wrong type: the path does.
    serde_path_to_error::deserialize(value).map_err(|e| invalid(e.to_string()))
}

/// Writes `value` as pretty JSON to `path` through a temporary file and a rename, so a reader
/// (or a crash) never sees half a file.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), RecordError> {
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(value).map_err(|e| RecordError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    })? + "\n";
    fs::write(&tmp, text).map_err(|e| RecordError::io(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| RecordError::io(path, e))
}

/// A command line as a record holds it: the program by its file name (`arena`, not the path of
/// the binary on the machine that ran it), then its arguments as typed.
pub fn command_line(mut args: impl Iterator<Item = String>) -> String {
    let program = args.next().unwrap_or_default();
    let program = std::path::Path::new(&program)
        .file_name()
        .map_or(program.clone(), |name| name.to_string_lossy().into_owned());
    std::iter::once(program)
        .chain(args)
        .collect::<Vec<_>>()
        .join(" ")
}

/// `path` as a record in `dir` holds it: an absolute path is written relative to `dir` (lexically,
/// with `..` where it lies outside; `dir` itself made absolute against the working directory),
/// so that a record names no directory of the machine it was made on and still finds its
/// neighbours when its tree is moved or copied; a relative path (as typed) is kept.
pub fn relative_to(path: &str, dir: &Path) -> String {
    let target = Path::new(path);
    if !target.is_absolute() {
        return path.to_string();
    }
    let Ok(base) = std::path::absolute(dir) else {
        return path.to_string();
    };
    let (target, base): (Vec<_>, Vec<_>) =
        (target.components().collect(), base.components().collect());
    let common = target.iter().zip(&base).take_while(|(a, b)| a == b).count();
    let mut out = std::path::PathBuf::new();
    for _ in common..base.len() {
        out.push("..");
    }
    for c in &target[common..] {
        out.push(c);
    }
    if out.as_os_str().is_empty() {
        ".".to_string()
    } else {
        out.display().to_string()
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::{command_line, parse_json, relative_to, LstmOutcome, RecordError};

    #[test]
    fn absolute_paths_are_written_relative_to_the_records_directory() {
        let run = Path::new("/data/study/seed_0/baseline/robot_0");
        assert_eq!(
            relative_to("/data/study/seed_0/baseline/robot_0/history.csv", run),
            "history.csv"
        );
        assert_eq!(
            relative_to("/data/study/seed_0/lstm/m.safetensors", run),
            "../../lstm/m.safetensors"
        );
        assert_eq!(
            relative_to("runs/x/history.csv", run),
            "runs/x/history.csv",
            "as typed"
        );
        assert_eq!(relative_to("/data/study/seed_0/baseline/robot_0", run), ".");
    }

    const OUTCOME: &str = r#"{"schema_version": 3, "language": "python", "data": ["h.csv"],
        "settings": {"epochs": 2, "batch_size": 32, "lr": 0.0005, "weight_decay": 1e-5,
                     "val_fraction": 0.2, "early_stopping": null},
        "seed": 3, "train_samples": 80, "val_samples": 20, "epochs_run": 2,
        "test_rmse_m": 0.03, "baseline_rmse_m": null, "wall_secs": 1.5}"#;

    fn error(text: &str) -> String {
        parse_json::<LstmOutcome>(Path::new("m.json"), text)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_valid_outcome_parses() {
        let o: LstmOutcome = parse_json(Path::new("m.json"), OUTCOME).unwrap();
        assert_eq!((o.seed, o.settings.epochs, o.baseline_rmse_m), (3, 2, None));
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let e = error(&OUTCOME.replace(r#""seed": 3, "#, ""));
        assert!(
            e.starts_with("m.json: ") && e.contains("missing field `seed`"),
            "{e}"
        );
        let e = error(&OUTCOME.replace(r#""lr": 0.0005"#, r#""lr": "fast""#));
        assert!(e.contains("settings.lr: invalid type: string"), "{e}");
        let e = error(&OUTCOME.replace(r#""seed": 3"#, r#""seed": 3, "sed": 4"#));
        assert!(e.contains("unknown field `sed`"), "{e}");
        let e = parse_json::<LstmOutcome>(Path::new("m.json"), &OUTCOME.replace(": 3,", ": 1,"));
        assert!(
            matches!(e, Err(RecordError::Version { found: Some(1), .. })),
            "{e:?}"
        );
    }

    #[test]
    fn a_command_line_names_its_program_by_file_name() {
        let args = [
            "/work/target/release/arena",
            "study",
            "s.toml",
            "--out",
            "runs/x",
        ];
        assert_eq!(
            command_line(args.iter().map(|a| a.to_string())),
            "arena study s.toml --out runs/x"
        );
        assert_eq!(command_line(std::iter::empty()), "");
    }
}
