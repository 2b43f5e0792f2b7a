//! The report's HTML templates (minijinja), embedded in the binary: the
//! markup and the prose of the pages, which a reader can review as text.
//! Values are escaped as [`esc`] escapes them (`& < > "`, the pages'
//! escaping since they were written by hand); HTML a section built itself
//! goes in as [`safe`].

use std::sync::OnceLock;

use minijinja::{AutoEscape, Environment, Error, UndefinedBehavior, Value};
use serde::Serialize;

use super::{ReportError, esc};

/// Every template, by name.
const TEMPLATES: &[(&str, &str)] = &[
    ("page.html", include_str!("templates/page.html")),
    ("compare.html", include_str!("templates/compare.html")),
    (
        "work_precision.html",
        include_str!("templates/work_precision.html"),
    ),
    (
        "impact_laws.html",
        include_str!("templates/impact_laws.html"),
    ),
    ("repose.html", include_str!("templates/repose.html")),
];

fn env() -> &'static Environment<'static> {
    static ENV: OnceLock<Environment<'static>> = OnceLock::new();
    ENV.get_or_init(|| {
        let mut env = Environment::new();
        // A line holding only a block tag leaves nothing in the output;
        // a template ends with its file's last newline.
        env.set_trim_blocks(true);
        env.set_lstrip_blocks(true);
        env.set_keep_trailing_newline(true);
        // A name the template uses and the context lacks is an error, not
        // an empty string.
        env.set_undefined_behavior(UndefinedBehavior::Strict);
        env.set_formatter(|out, state, value| {
            let written = if value.is_safe() || state.auto_escape() == AutoEscape::None {
                write!(out, "{value}")
            } else {
                out.write_str(&esc(&value.to_string()))
            };
            written.map_err(Error::from)
        });
        for (name, source) in TEMPLATES {
            // The templates are part of the binary: the tests render each.
            env.add_template(name, source)
                .unwrap_or_else(|e| panic!("template {name}: {e:#}"));
        }
        env
    })
}

/// Render template `name` with `ctx`.
pub(crate) fn render<S: Serialize>(name: &str, ctx: S) -> Result<String, ReportError> {
    env()
        .get_template(name)
        .and_then(|t| t.render(ctx))
        .map_err(|e| ReportError::Other(format!("template {name}: {e:#}")))
}

/// HTML to put in a template as it is.
pub(crate) fn safe(html: &str) -> Value {
    Value::from_safe_string(html.to_string())
}
