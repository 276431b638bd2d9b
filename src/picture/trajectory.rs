//! Trajectory plots (thesis Fig. 7.10): one panel per axis, time across, several series per
//! panel; NaN breaks a line, so gaps show.

use super::Canvas;

/// One named, coloured trajectory to plot, e.g. a marker over a take.
pub struct Series<'a> {
    /// Label in the legend.
    pub name: &'a str,
    /// Colour of its lines and legend label.
    pub colour: [u8; 3],
    /// Samples per frame, one array per axis (x, y, z); NaN where missing.
    pub values: &'a [[f64; 3]],
    /// Drawn within the range of the other series, a sample beyond it at the panel's edge
    /// (samples taken out as spikes, which would flatten the rest).
    pub clipped: bool,
}

/// Draws `series` over time in three stacked panels (x, y, z), each scaled to its own range.
pub fn draw_trajectories(
    title: &str,
    rate_hz: f64,
    series: &[Series],
    width: u32,
    height: u32,
) -> Canvas {
    let mut canvas = Canvas::new(width, height, [255, 255, 255]);
    canvas.text(8, 6, title, 1, [0, 0, 0], [255, 255, 255]);
    let frames = series
        .iter()
        .map(|s| s.values.len())
        .max()
        .unwrap_or(0)
        .max(2);
    let (left, right, top) = (70.0f32, width as f32 - 12.0, 24.0f32);
    let panel_h = (height as f32 - top - 24.0) / 3.0;
    for axis in 0..3 {
        let (lo, hi) = series
            .iter()
            .filter(|s| !s.clipped)
            .flat_map(|s| s.values.iter().map(|v| v[axis]))
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let (lo, hi) = if lo < hi {
            (lo, hi)
        } else {
            (lo - 1e-3, lo + 1e-3)
        };
        let y0 = top + axis as f32 * panel_h;
        let to_px = |f: usize, v: f64| {
            (
                left + (right - left) * f as f32 / (frames - 1) as f32,
                y0 + panel_h - 8.0 - (panel_h - 16.0) * ((v - lo) / (hi - lo)) as f32,
            )
        };
        canvas.line(
            (left, y0 + panel_h - 4.0),
            (right, y0 + panel_h - 4.0),
            [200, 200, 200],
        );
        canvas.text(
            4,
            y0 as i32 + 4,
            &format!("{} mm", ["x", "y", "z"][axis]),
            1,
            [0, 0, 0],
            [255, 255, 255],
        );
        canvas.text(
            4,
            y0 as i32 + 16,
            &format!("{:.1}", hi * 1000.0),
            1,
            [90, 90, 90],
            [255, 255, 255],
        );
        canvas.text(
            4,
            (y0 + panel_h) as i32 - 20,
            &format!("{:.1}", lo * 1000.0),
            1,
            [90, 90, 90],
            [255, 255, 255],
        );
        for s in series {
            let mut prev: Option<(f32, f32)> = None;
            for (f, v) in s.values.iter().enumerate() {
                let v = v[axis];
                if !v.is_finite() {
                    prev = None;
                    continue;
                }
                let p = to_px(f, if s.clipped { v.clamp(lo, hi) } else { v });
                let next = s.values.get(f + 1).is_some_and(|n| n[axis].is_finite());
                match prev {
                    Some(q) => canvas.line(q, p, s.colour),
                    // A sample alone (one frame filled or taken out) as a dot one can see.
                    None if !next => {
                        for (dx, dy) in (-1..=1).flat_map(|x| (-1..=1).map(move |y| (x, y))) {
                            canvas.put(p.0 as i32 + dx, p.1 as i32 + dy, s.colour);
                        }
                    }
                    None => canvas.put(p.0 as i32, p.1 as i32, s.colour),
                }
                prev = Some(p);
            }
        }
    }
    let seconds = (frames - 1) as f64 / rate_hz;
    canvas.text(
        left as i32,
        height as i32 - 14,
        "0 s",
        1,
        [90, 90, 90],
        [255, 255, 255],
    );
    canvas.text(
        right as i32 - 60,
        height as i32 - 14,
        &format!("{seconds:.1} s"),
        1,
        [90, 90, 90],
        [255, 255, 255],
    );
    let mut x = left as i32 + 80;
    for s in series {
        canvas.text(x, height as i32 - 14, s.name, 1, s.colour, [255, 255, 255]);
        x += 8 * s.name.len() as i32 + 24;
    }
    canvas
}
