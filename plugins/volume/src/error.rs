//! The errors of reading and writing volumes: which file, what is wrong with it, and the cause
//! (an I/O or decoder error) as the error's `source()`.

use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// An error that caused another.
pub type Cause = Arc<dyn Error + Send + Sync + 'static>;

/// What is wrong, before the file it concerns is named: a message and, where one caused it,
/// the underlying error. Readers build it deep inside and [`LoadError::new`] names the file.
#[derive(Clone, Debug)]
pub struct Problem {
    pub text: String,
    pub cause: Option<Cause>,
}

impl Problem {
    pub fn caused(text: impl Into<String>, cause: impl Error + Send + Sync + 'static) -> Self {
        Self {
            text: text.into(),
            cause: Some(Arc::new(cause)),
        }
    }
}

impl From<String> for Problem {
    fn from(text: String) -> Self {
        Self { text, cause: None }
    }
}

impl From<&str> for Problem {
    fn from(text: &str) -> Self {
        text.to_string().into()
    }
}

/// The one error every loader returns: which file, what is wrong with it, and its cause.
#[derive(Clone, Debug)]
pub struct LoadError {
    pub path: PathBuf,
    pub problem: String,
    cause: Option<Cause>,
}

impl LoadError {
    pub fn new(path: impl AsRef<Path>, problem: impl Into<Problem>) -> Self {
        let problem = problem.into();
        Self {
            path: path.as_ref().to_path_buf(),
            problem: problem.text,
            cause: problem.cause,
        }
    }

    /// The file and the problem, the cause kept as the error's source.
    pub fn caused(
        path: impl AsRef<Path>,
        problem: impl Into<String>,
        cause: impl Error + Send + Sync + 'static,
    ) -> Self {
        Self::new(path, Problem::caused(problem, cause))
    }
}

impl std::fmt::Display for LoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.problem)
    }
}

impl Error for LoadError {
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        self.cause.as_deref().map(|c| c as &(dyn Error + 'static))
    }
}

impl From<LoadError> for Problem {
    /// A load error inside another file's reading (a data file, a DICOMDIR's image): the
    /// message names the inner file, the cause stays.
    fn from(e: LoadError) -> Self {
        Self {
            text: e.to_string(),
            cause: e.cause,
        }
    }
}

/// An error writing a volume, label map or mesh: the file, what failed, and the I/O error.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub problem: String,
    #[source]
    pub cause: Option<std::io::Error>,
}

impl WriteError {
    /// A file that cannot hold what is asked of it (a format's limit, an unknown extension).
    pub fn refused(path: impl AsRef<Path>, problem: impl Into<String>) -> Self {
        Self {
            path: path.as_ref().to_path_buf(),
            problem: problem.into(),
            cause: None,
        }
    }

    /// Writing `path` failed with `cause`.
    pub fn io(path: impl AsRef<Path>, cause: std::io::Error) -> Self {
        Self {
            path: path.as_ref().to_path_buf(),
            problem: "cannot write".into(),
            cause: Some(cause),
        }
    }
}

/// An error and its causes on one line ("outer: inner: innermost"), as the CLI prints them. A
/// cause whose text the outer message already quotes is not repeated.
pub fn error_line(e: &dyn Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let s_text = s.to_string();
        if !text.contains(&s_text) {
            text.push_str(": ");
            text.push_str(&s_text);
        }
        source = s.source();
    }
    text
}

/// `impl From<E> for String` for each typed error `E`, as [`error_line`] writes it: callers
/// whose errors are one-line messages (the command line) take typed errors with `?`.
#[macro_export]
macro_rules! error_messages {
    ($($error:ty),* $(,)?) => {
        $(impl From<$error> for String {
            fn from(e: $error) -> String {
                $crate::error::error_line(&e)
            }
        })*
    };
}

error_messages!(
    LoadError,
    WriteError,
    crate::VolumeError,
    crate::GeometryError
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cause_is_the_source_and_the_line_holds_both() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = LoadError::caused("/data/ct.nrrd", "cannot read", io);
        assert_eq!(e.to_string(), "/data/ct.nrrd: cannot read");
        assert_eq!(
            e.source().map(|s| s.to_string()).as_deref(),
            Some("No such file or directory")
        );
        assert_eq!(
            String::from(e),
            "/data/ct.nrrd: cannot read: No such file or directory"
        );
    }

    #[test]
    fn a_problem_keeps_its_cause_through_the_file_naming_it() {
        let inner = LoadError::caused(
            "/data/ct.raw",
            "cannot read",
            std::io::Error::other("Input/output error"),
        );
        let outer = LoadError::new("/data/ct.nhdr", Problem::from(inner));
        assert_eq!(
            error_line(&outer),
            "/data/ct.nhdr: /data/ct.raw: cannot read: Input/output error"
        );
    }
}
