//! The impact, animated: a side view of the slice through the ball's path,
//! drawn from a run's `trajectory.xyz`, as one SVG whose frames are shown in
//! turn by SMIL `<animate>` elements. It plays in an `<img>` offline, with
//! no script, no plugin and no network.

use std::fmt::Write as _;
use std::io::BufRead;
use std::path::Path;

use super::esc;
use crate::engine::BodyInit;
use crate::scenario::params::Material;
use crate::store::xyz::parse_xyz;

/// Frames in an animation at most.
pub const MAX_FRAMES: usize = 48;
/// Frames of the animation are at least this far apart in shot time [s]
/// (every k-th stored frame when `output.trajectory_every` is finer).
pub const MIN_FRAME_DT: f64 = 2e-3;
/// Half width of the slice |x − W/2| drawn [m] (as in the static side view).
pub const SLICE_HALF: f64 = 0.03;
/// Seconds each frame is shown when the animation plays.
pub const FRAME_SECONDS: f64 = 0.15;
/// Speeds below this colour as the slowest class [m/s].
pub const V_FLOOR: f64 = 1e-3;

/// One stored frame: phase time and bodies.
#[derive(Debug, Clone)]
pub struct Frame {
    pub time: f64,
    pub bodies: Vec<BodyInit>,
}

fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    header
        .split_whitespace()
        .find_map(|t| t.strip_prefix(key)?.strip_prefix('='))
}

/// The shot frames of `trajectory.xyz` the animation shows: frames at least
/// [`MIN_FRAME_DT`] apart from the start of the shot, [`MAX_FRAMES`] at most.
/// Frames of the settle phase (a run that settled its own bed) are skipped
/// without being parsed, and reading stops once enough frames are in.
pub fn read_shot_frames(path: &Path) -> Result<Vec<Frame>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut r = std::io::BufReader::new(f);
    let mut frames: Vec<Frame> = Vec::new();
    let mut line = String::new();
    let mut lineno = 0usize;
    let mut next_t = 0.0f64;
    loop {
        line.clear();
        if r.read_line(&mut line).map_err(|e| e.to_string())? == 0 {
            break;
        }
        lineno += 1;
        if line.trim().is_empty() {
            continue;
        }
        let n: usize = line
            .trim()
            .parse()
            .map_err(|_| format!("{}:{lineno}: expected the number of bodies", path.display()))?;
        let mut header = String::new();
        r.read_line(&mut header).map_err(|e| e.to_string())?;
        lineno += 1;
        let phase = header_value(&header, "phase").unwrap_or("shot");
        let time: f64 = header_value(&header, "Time")
            .and_then(|t| t.parse().ok())
            .unwrap_or(f64::NAN);
        let wanted = phase == "shot" && time.is_finite() && time >= next_t - 1e-9;
        if !wanted {
            for _ in 0..n {
                line.clear();
                r.read_line(&mut line).map_err(|e| e.to_string())?;
            }
            lineno += n;
            continue;
        }
        let mut text = format!("{n}\n{header}");
        for _ in 0..n {
            line.clear();
            r.read_line(&mut line).map_err(|e| e.to_string())?;
            text.push_str(&line);
        }
        let bodies =
            parse_xyz(&text, &path.display().to_string(), |_| 1.0).map_err(|e| e.to_string())?;
        lineno += n;
        next_t = time + MIN_FRAME_DT;
        frames.push(Frame { time, bodies });
        if frames.len() >= MAX_FRAMES {
            break;
        }
    }
    Ok(frames)
}

/// Colour of class `k` of `n` (dark blue, slow → yellow → red, fast).
fn class_colour(k: usize, n: usize) -> String {
    let f = k as f64 / (n - 1).max(1) as f64;
    let (r, g, b) = if f < 0.5 {
        let u = f * 2.0;
        (30.0 + 225.0 * u, 60.0 + 180.0 * u, 160.0 - 120.0 * u)
    } else {
        let u = (f - 0.5) * 2.0;
        (255.0, 240.0 - 200.0 * u, 40.0)
    };
    format!("#{:02x}{:02x}{:02x}", r as u8, g as u8, b as u8)
}

/// Colour classes of the speed scale.
const CLASSES: usize = 12;

/// The animation SVG of `frames` in a box of side `side` [m]; `title` on top.
/// Beads in the slice |x − W/2| < [`SLICE_HALF`] are coloured by speed on a
/// log scale from [`V_FLOOR`] to the fastest bead of the frames; the ball is
/// dark grey. `None` when there is no frame.
pub fn animation_svg(title: &str, frames: &[Frame], side: f64) -> Option<String> {
    if frames.is_empty() {
        return None;
    }
    let xc = side / 2.0;
    let in_slice = |b: &BodyInit| (b.pos.x - xc).abs() < SLICE_HALF;
    let speed = |b: &BodyInit| b.vel.norm();
    let vmax = frames
        .iter()
        .flat_map(|f| f.bodies.iter())
        .filter(|b| b.material == Material::Bead && in_slice(b))
        .map(speed)
        .filter(|v| v.is_finite())
        .fold(V_FLOOR * 10.0, f64::max);
    // Height: the bed and the ball's start, within reason.
    let ztop = frames
        .iter()
        .flat_map(|f| f.bodies.iter())
        .filter(|b| b.pos.z.is_finite() && (b.material == Material::Ball || in_slice(b)))
        .map(|b| b.pos.z + b.radius)
        .fold(side * 0.3, f64::max)
        .min(side * 3.0);
    let (ml, mr, mt, mb) = (60.0, 110.0, 40.0, 44.0);
    let pw = 560.0;
    let scale = pw / side;
    let ph = ztop * scale;
    let (w, h) = (ml + pw + mr, mt + ph + mb);
    let px = |y: f64| ml + y * scale;
    let py = |z: f64| mt + ph - z * scale;
    let (l0, l1) = (V_FLOOR.log10(), vmax.log10());
    let class_of = |v: f64| -> usize {
        let f = ((v.max(V_FLOOR).log10() - l0) / (l1 - l0)).clamp(0.0, 1.0);
        ((f * CLASSES as f64) as usize).min(CLASSES - 1)
    };
    let n = frames.len();
    let period = FRAME_SECONDS * n as f64 + 1.0; // the last frame holds 1 s
    let mut s = String::with_capacity(64 * 1024);
    let _ = writeln!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"sans-serif\">"
    );
    s.push_str("<style>");
    for k in 0..CLASSES {
        let _ = write!(s, ".c{k}{{fill:{}}}", class_colour(k, CLASSES));
    }
    s.push_str(".ball{fill:#333333;fill-opacity:0.8}</style>\n");
    let _ = writeln!(
        s,
        "<rect width=\"{w:.0}\" height=\"{h:.0}\" fill=\"#ffffff\"/>\n<text x=\"{:.0}\" y=\"22\" text-anchor=\"middle\" font-size=\"16\">{}</text>",
        w / 2.0,
        esc(title)
    );
    // Axes: the box floor and walls, ticks every 0.1 m.
    let _ = writeln!(
        s,
        "<rect x=\"{ml}\" y=\"{mt}\" width=\"{pw}\" height=\"{ph:.1}\" fill=\"none\" stroke=\"#888888\"/>"
    );
    let mut y = 0.0;
    while y <= side + 1e-9 {
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"11\">{y:.1}</text>",
            px(y),
            mt + ph + 15.0
        );
        y += 0.1;
    }
    let mut z = 0.0;
    while z <= ztop + 1e-9 {
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\" font-size=\"11\">{z:.1}</text>",
            ml - 5.0,
            py(z) + 4.0
        );
        z += 0.1;
    }
    let _ = writeln!(
        s,
        "<text x=\"{:.0}\" y=\"{:.0}\" text-anchor=\"middle\" font-size=\"13\">y [m]</text>\n<text x=\"16\" y=\"{:.0}\" text-anchor=\"middle\" font-size=\"13\" transform=\"rotate(-90 16 {:.0})\">z [m]</text>",
        ml + pw / 2.0,
        mt + ph + 34.0,
        mt + ph / 2.0,
        mt + ph / 2.0
    );
    // Colour bar (log speed), labels right of the bar.
    let (bx, bw) = (ml + pw + 18.0, 14.0);
    let _ = writeln!(
        s,
        "<text x=\"{bx}\" y=\"{:.0}\" font-size=\"12\">|v| [m/s]</text>",
        mt - 6.0
    );
    let bh = ph.min(300.0);
    for k in 0..CLASSES {
        let y0 = mt + bh * (1.0 - (k + 1) as f64 / CLASSES as f64);
        let _ = writeln!(
            s,
            "<rect x=\"{bx}\" y=\"{y0:.1}\" width=\"{bw}\" height=\"{:.1}\" class=\"c{k}\"/>",
            bh / CLASSES as f64 + 0.5
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{:.0}\" y=\"{:.0}\" font-size=\"11\">{:.1e}</text>\n<text x=\"{:.0}\" y=\"{:.0}\" font-size=\"11\">≤{V_FLOOR:.0e}</text>",
        bx + bw + 4.0,
        mt + 9.0,
        vmax,
        bx + bw + 4.0,
        mt + bh
    );
    // Frames.
    for (k, f) in frames.iter().enumerate() {
        let (a, b) = (
            FRAME_SECONDS * k as f64 / period,
            FRAME_SECONDS * (k + 1) as f64 / period,
        );
        let (values, times) = if n == 1 {
            ("visible".to_string(), "0".to_string())
        } else if k == 0 {
            ("visible;hidden".into(), format!("0;{b:.5}"))
        } else if k + 1 == n {
            ("hidden;visible".into(), format!("0;{a:.5}"))
        } else {
            ("hidden;visible;hidden".into(), format!("0;{a:.5};{b:.5}"))
        };
        let _ = writeln!(
            s,
            "<g class=\"frame\" visibility=\"{}\"><animate attributeName=\"visibility\" calcMode=\"discrete\" values=\"{values}\" keyTimes=\"{times}\" dur=\"{period:.3}s\" repeatCount=\"indefinite\"/>",
            if k == 0 { "visible" } else { "hidden" }
        );
        for b in f
            .bodies
            .iter()
            .filter(|b| b.material == Material::Bead && in_slice(b))
        {
            if !(b.pos.y.is_finite() && b.pos.z.is_finite()) || b.pos.z > ztop {
                continue;
            }
            let _ = writeln!(
                s,
                "<circle cx=\"{:.0}\" cy=\"{:.0}\" r=\"{:.1}\" class=\"c{}\"/>",
                px(b.pos.y),
                py(b.pos.z),
                b.radius * scale,
                class_of(speed(b))
            );
        }
        for b in f.bodies.iter().filter(|b| b.material == Material::Ball) {
            if b.pos.z.is_finite() && b.pos.z - b.radius < ztop {
                let _ = writeln!(
                    s,
                    "<circle cx=\"{:.0}\" cy=\"{:.0}\" r=\"{:.1}\" class=\"ball\"/>",
                    px(b.pos.y),
                    py(b.pos.z),
                    b.radius * scale
                );
            }
        }
        let _ = writeln!(
            s,
            "<text x=\"{:.0}\" y=\"{:.0}\" font-size=\"13\">t = {:.1} ms</text></g>",
            ml + 8.0,
            mt + 16.0,
            f.time * 1e3
        );
    }
    s.push_str("</svg>\n");
    Some(s)
}
