//! Which variable of a MATLAB file to read, for both readers (level 5, `mat`, and v7.3 HDF5,
//! `mat73`): the one named, or the only numeric one, with errors that list what the file holds.

use std::path::Path;

use super::npy::Array;
use crate::error::{Error, Result};

/// What penumbra reads of a .mat file, for messages.
pub(super) const WHAT: &str = "penumbra reads real numeric arrays (double, single, integer)";

/// The variable to read among a file's top-level `vars` (name, what became of it): the one
/// named `variable`, or with `None` the only numeric one; an error naming `path` that lists
/// the variables when there is no such one or several.
pub(super) fn choose(mut vars: Vec<(Option<String>, State)>, variable: Option<&str>, path: &Path) -> Result<(String, State)> {
    let bad = |m: String| Error::bad_array(path, m);
    let hidden = vars.iter().filter(|(_, s)| matches!(s, State::Hidden)).count();
    let listing = || {
        let mut parts: Vec<String> = vars
            .iter()
            .filter_map(|(n, s)| match s {
                State::Numeric(_) => Some(format!("`{}`", n.as_deref()?)),
                State::Refused(why) => Some(format!("`{}` ({why})", n.as_deref()?)),
                State::Hidden => None,
            })
            .collect();
        if hidden > 0 {
            parts.push(format!("{hidden} compressed variable(s) of a non-numeric class (char, cell, struct, sparse or object) whose names matfile does not read"));
        }
        if parts.is_empty() { "none".to_string() } else { parts.join(", ") }
    };
    let numeric = |v: &(Option<String>, State)| matches!(v.1, State::Numeric(_));
    let found = match variable {
        Some(v) => match vars.iter().position(|(n, _)| n.as_deref() == Some(v)) {
            Some(i) => i,
            None => return Err(bad(format!("has no variable `{v}`; its variables: {}", listing()))),
        },
        None => match vars.iter().filter(|v| numeric(v)).count() {
            1 => vars.iter().position(numeric).expect("one numeric variable"),
            0 => return Err(bad(format!("holds no numeric variable ({WHAT}); its variables: {}", listing()))),
            _ => {
                let names: Vec<String> = vars.iter().filter(|v| numeric(v)).filter_map(|(n, _)| Some(format!("`{}`", n.as_deref()?))).collect();
                return Err(bad(format!("holds several numeric variables ({}); pass the name of the one to read", names.join(", "))));
            }
        },
    };
    let (name, state) = vars.swap_remove(found);
    Ok((name.unwrap_or_default(), state))
}

/// What became of one variable.
pub(super) enum State {
    /// Numeric; decoded when it was a candidate.
    Numeric(Option<Array>),
    /// Not readable: its class ("char", "complex", ...).
    Refused(&'static str),
    /// A compressed variable matfile skips (non-numeric): its name is unknown.
    Hidden,
}
