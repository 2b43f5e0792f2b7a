//! The report's HTML templates (minijinja), embedded in the binary: the
//! markup and the prose of the pages, which a reader can review as text.
//! Values are escaped as [`esc`] escapes them (`& < > "`, the pages'
//! escaping since they were written by hand); HTML a section built itself
//! goes in as [`safe`]. The figures' captions are plain text: macros of
//! the `*_captions.txt` templates, called by [`caption`].

use std::sync::OnceLock;

use minijinja::value::Kwargs;
use minijinja::{AutoEscape, Environment, Error, UndefinedBehavior, Value};
use serde::Serialize;

use super::chart::{GEO, GEO_BAND};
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
    (
        "no_trajectory.html",
        include_str!("templates/no_trajectory.html"),
    ),
    (
        "study_captions.txt",
        include_str!("templates/study_captions.txt"),
    ),
    (
        "numerics_captions.txt",
        include_str!("templates/numerics_captions.txt"),
    ),
    (
        "animations_captions.txt",
        include_str!("templates/animations_captions.txt"),
    ),
    (
        "compare_captions.txt",
        include_str!("templates/compare_captions.txt"),
    ),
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
        // The statistic of the log-axis curves, for captions.
        env.add_global("geo", GEO);
        env.add_global("geo_band", GEO_BAND);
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

/// Caption `name` (a macro of the text template `template`) with the named
/// arguments of `args`, a `context!`.
pub(crate) fn caption(template: &str, name: &str, args: Value) -> Result<String, ReportError> {
    let call = || -> Result<String, Error> {
        let kwargs: Kwargs = args
            .try_iter()?
            .map(|k| Ok((k.to_string(), args.get_item(&k)?)))
            .collect::<Result<_, Error>>()?;
        let captured = env().get_template(template)?.render_captured(())?;
        captured.state().call_macro(name, &[Value::from(kwargs)])
    };
    call().map_err(|e| ReportError::Other(format!("template {template}, {name}: {e:#}")))
}

/// HTML to put in a template as it is.
pub(crate) fn safe(html: &str) -> Value {
    Value::from_safe_string(html.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_template_parses() {
        for (name, _) in TEMPLATES {
            assert!(env().get_template(name).is_ok(), "{name}");
        }
    }

    #[test]
    fn html_values_are_escaped_as_the_pages_always_were() {
        let t = env()
            .template_from_named_str("t.html", "{{ x }}|{{ y }}")
            .unwrap();
        let out = t
            .render(minijinja::context! { x => "a/b & 'c' <d> \"e\"", y => safe("<br>") })
            .unwrap();
        assert_eq!(out, "a/b &amp; 'c' &lt;d&gt; &quot;e&quot;|<br>");
    }

    #[test]
    fn a_missing_value_is_an_error() {
        assert!(render("page.html", minijinja::context! {}).is_err());
    }
}
