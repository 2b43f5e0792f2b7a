//! Bed files in extended XYZ (OVITO, ASE): `Lattice`, `pbc="F F F"` and the
//! properties id, type, pos, radius, velo, mass (and omega when spinning).
//! Floats are written with Rust's shortest round-trip text, so a bed read back
//! is bit-identical to the one written.

use std::path::Path;

use crate::engine::{BodyInit, V3};
use crate::scenario::params::Material;

/// Errors reading a bed file.
#[derive(Debug, thiserror::Error)]
pub enum XyzError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: String,
        line: usize,
        msg: String,
    },
}

/// Extended-XYZ text of `bodies` in a box of side `side`.
pub fn to_xyz(bodies: &[BodyInit], side: f64, time: f64) -> String {
    let mut out = Vec::with_capacity(64 + bodies.len() * 160);
    // Writing into memory cannot fail.
    let _ = write_xyz(&mut out, bodies.iter().copied(), side, time);
    String::from_utf8(out).expect("the text is ASCII")
}

/// [`to_xyz`] streamed to `out` from bodies made on the fly (read twice:
/// for the count and top, then the lines), so that a run's bed and final
/// state are written without a copy of the bodies or of the text.
pub fn write_xyz<I>(
    out: &mut impl std::io::Write,
    bodies: I,
    side: f64,
    time: f64,
) -> std::io::Result<()>
where
    I: Iterator<Item = BodyInit> + Clone,
{
    let (n, top) = bodies.clone().fold((0usize, side), |(n, t), b| {
        (n + 1, t.max(b.pos.z + b.radius))
    });
    writeln!(out, "{n}")?;
    writeln!(
        out,
        "Lattice=\"{side} 0 0 0 {side} 0 0 0 {top}\" Origin=\"0 0 0\" \
         Properties=id:I:1:type:I:1:pos:R:3:radius:R:1:velo:R:3:mass:R:1:omega:R:3 \
         Time={time} pbc=\"F F F\""
    )?;
    for b in bodies {
        let ty = match b.material {
            Material::Bead => 1,
            Material::Ball => 2,
        };
        writeln!(
            out,
            "{} {} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
            b.id,
            ty,
            b.pos.x,
            b.pos.y,
            b.pos.z,
            b.radius,
            b.vel.x,
            b.vel.y,
            b.vel.z,
            b.mass,
            b.omega.x,
            b.omega.y,
            b.omega.z
        )?;
    }
    Ok(())
}

/// Read bodies from an extended-XYZ file with at least pos and radius
/// (id, type, velo, mass, omega optional; mass then comes from `mass_of`).
pub fn read_xyz(path: &Path, mass_of: impl Fn(f64) -> f64) -> Result<Vec<BodyInit>, XyzError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| XyzError::Io {
        path: p.clone(),
        source,
    })?;
    parse_xyz(&text, &p, mass_of)
}

/// Parse extended-XYZ text (see [`read_xyz`]).
pub fn parse_xyz(
    text: &str,
    p: &str,
    mass_of: impl Fn(f64) -> f64,
) -> Result<Vec<BodyInit>, XyzError> {
    let err = |line: usize, msg: String| XyzError::Parse {
        path: p.to_string(),
        line,
        msg,
    };
    let mut lines = text.lines();
    let n: usize = lines
        .next()
        .and_then(|l| l.trim().parse().ok())
        .ok_or_else(|| err(1, "first line must be the number of bodies".into()))?;
    let header = lines
        .next()
        .ok_or_else(|| err(2, "missing comment line".into()))?;
    let props = header
        .split_whitespace()
        .find_map(|t| t.strip_prefix("Properties="))
        .ok_or_else(|| err(2, "no Properties= on the comment line".into()))?;
    // name -> (first column, count)
    let mut cols: Vec<(String, usize, usize)> = Vec::new();
    let parts: Vec<&str> = props.split(':').collect();
    if !parts.len().is_multiple_of(3) {
        return Err(err(2, format!("malformed Properties={props}")));
    }
    let mut c = 0;
    for t in parts.chunks(3) {
        let k: usize = t[2]
            .parse()
            .map_err(|_| err(2, format!("bad column count in Properties: {}", t[2])))?;
        cols.push((t[0].to_string(), c, k));
        c += k;
    }
    let find = |name: &str| {
        cols.iter()
            .find(|(n, _, _)| n == name)
            .map(|&(_, s, k)| (s, k))
    };
    let pos = find("pos").ok_or_else(|| err(2, "Properties has no pos".into()))?;
    let radius = find("radius").ok_or_else(|| err(2, "Properties has no radius".into()))?;
    let (id, ty, velo, mass, omega) = (
        find("id"),
        find("type"),
        find("velo"),
        find("mass"),
        find("omega"),
    );
    let mut out = Vec::with_capacity(n);
    for (k, line) in lines.take(n).enumerate() {
        let ln = k + 3;
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < c {
            return Err(err(ln, format!("expected {c} columns, found {}", f.len())));
        }
        let num = |i: usize| -> Result<f64, XyzError> {
            f[i].parse::<f64>()
                .map_err(|_| err(ln, format!("not a number: {}", f[i])))
        };
        let v3 =
            |s: usize| -> Result<V3, XyzError> { Ok(V3::new(num(s)?, num(s + 1)?, num(s + 2)?)) };
        let r = num(radius.0)?;
        if r.is_nan() || r <= 0.0 {
            return Err(err(ln, format!("radius must be > 0, found {r}")));
        }
        out.push(BodyInit {
            id: match id {
                Some((s, _)) => num(s)? as u32,
                None => k as u32 + 1,
            },
            pos: v3(pos.0)?,
            vel: match velo {
                Some((s, _)) => v3(s)?,
                None => V3::zeros(),
            },
            omega: match omega {
                Some((s, _)) => v3(s)?,
                None => V3::zeros(),
            },
            radius: r,
            mass: match mass {
                Some((s, _)) => num(s)?,
                None => mass_of(2.0 * r),
            },
            material: match ty {
                Some((s, _)) if num(s)? == 2.0 => Material::Ball,
                _ => Material::Bead,
            },
        });
    }
    if out.len() != n {
        return Err(err(
            out.len() + 3,
            format!("file ends after {} of {n} bodies", out.len()),
        ));
    }
    Ok(out)
}
