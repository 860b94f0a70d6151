//! Where the model files come from: compiled into the binary, or a directory.
//!
//! The shipped models (`models/` of the source tree) are embedded at build time, so
//! `tpdg serve` and `tpdg solve` work from any working directory and after `cargo install`.
//! The files in `models/` stay the source of truth: a rebuild embeds whatever they hold. A
//! configured `models.dir` (or `--models DIR`) overrides the embedded set, e.g. for models
//! retrained on another configuration.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use serde::Serialize;

/// The model files compiled into the binary: name and bytes.
const EMBEDDED: [(&str, &[u8]); 5] = [
    (
        "manifest.json",
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/models/manifest.json")),
    ),
    (
        "constraints.onnx",
        include_bytes!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/models/constraints.onnx"
        )),
    ),
    (
        "tf.onnx",
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/models/tf.onnx")),
    ),
    (
        "fixture.json",
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/models/fixture.json")),
    ),
    (
        "test_split.json",
        include_bytes!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/models/test_split.json"
        )),
    ),
];

/// A set of model files: `manifest.json`, the ONNX graphs it names, and optionally the
/// training script's `fixture.json` and `test_split.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", content = "dir", rename_all = "snake_case")]
pub enum ModelSource {
    /// The shipped models, compiled into the binary.
    Embedded,
    /// A model directory on disk.
    Dir(PathBuf),
}

impl ModelSource {
    /// The source a `models.dir` setting names: empty means the embedded models.
    pub fn from_dir_setting(dir: &Path) -> Self {
        if dir.as_os_str().is_empty() {
            ModelSource::Embedded
        } else {
            ModelSource::Dir(dir.to_path_buf())
        }
    }

    /// `--models DIR` when given, else the configured `models.dir`.
    pub fn choose(flag: Option<&Path>, configured: &Path) -> Self {
        match flag {
            Some(d) => ModelSource::Dir(d.to_path_buf()),
            None => Self::from_dir_setting(configured),
        }
    }

    /// Where file `name` is, for messages: `DIR/name`, or `embedded:models/name`.
    pub fn location(&self, name: &str) -> String {
        match self {
            ModelSource::Embedded => format!("embedded:models/{name}"),
            ModelSource::Dir(d) => d.join(name).display().to_string(),
        }
    }

    /// The source itself, for messages and `/v1/model`: the directory, or `embedded`.
    pub fn describe(&self) -> String {
        match self {
            ModelSource::Embedded => "embedded".into(),
            ModelSource::Dir(d) => d.display().to_string(),
        }
    }

    /// The bytes of file `name` (`NotFound` when the source has no such file).
    pub fn read(&self, name: &str) -> std::io::Result<Cow<'static, [u8]>> {
        match self {
            ModelSource::Embedded => EMBEDDED
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, bytes)| Cow::Borrowed(*bytes))
                .ok_or_else(|| {
                    std::io::Error::new(
                        std::io::ErrorKind::NotFound,
                        format!("no embedded model file {name}"),
                    )
                }),
            ModelSource::Dir(d) => std::fs::read(d.join(name)).map(Cow::Owned),
        }
    }

    /// Whether the source has file `name`.
    pub fn has(&self, name: &str) -> bool {
        match self {
            ModelSource::Embedded => EMBEDDED.iter().any(|(n, _)| *n == name),
            ModelSource::Dir(d) => d.join(name).is_file(),
        }
    }
}

impl From<&Path> for ModelSource {
    /// A directory; the empty path means the embedded models (as in `models.dir`).
    fn from(dir: &Path) -> Self {
        ModelSource::from_dir_setting(dir)
    }
}

impl From<&ModelSource> for ModelSource {
    fn from(s: &ModelSource) -> Self {
        s.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The embedded files are the ones in `models/` byte for byte (the binary was built from
    /// this tree), and a directory source reads the same bytes.
    #[test]
    fn embedded_files_are_the_shipped_files() {
        let dir = ModelSource::Dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("models"));
        for (name, _) in EMBEDDED {
            assert_eq!(
                ModelSource::Embedded.read(name).unwrap(),
                dir.read(name).unwrap(),
                "{name}"
            );
        }
        let e = ModelSource::Embedded.read("nope.onnx").unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        assert_eq!(
            ModelSource::from_dir_setting(Path::new("")),
            ModelSource::Embedded
        );
        assert_eq!(
            ModelSource::choose(Some(Path::new("m")), Path::new("")),
            ModelSource::Dir("m".into())
        );
    }
}
