//! The picture of a localized run: tracks on the orthophoto above, error against distance
//! below.
//!
//! The top panel is the orthophoto (scaled to [`PANEL_PX`] wide) with each track drawn as a
//! coloured line in map coordinates; the bottom panel plots each track's error (metres,
//! vertical, from 0 to the largest error) against the distance travelled (horizontal), with
//! grid lines every [`grid_step`] metres of error, each labelled on the left, and the
//! distance at both ends of the axis (digits in a built-in 3 x 5 pixel font, drawn 2x).

use crate::io::geotiff::Raster;
use crate::matching::geom::Pose2;
use crate::raster::Grid;

/// Width of the picture, pixels.
pub const PANEL_PX: usize = 900;
/// Height of the error panel, pixels.
const PLOT_PX: usize = 260;

/// One drawn track: its colour and a pose (or none) per frame.
pub struct Trace<'a> {
    /// Line colour.
    pub colour: [u8; 3],
    /// The track's pose at each frame.
    pub poses: &'a [Option<Pose2>],
}

/// The run picture over `ortho` (an 8-bit image: RGB, or grey from its first band).
/// `truth` is the true pose per frame (the distance axis and each track's error), `traces`
/// the tracks to draw; the true path is drawn in white.
pub fn run_picture(ortho: &Raster, truth: &[Pose2], traces: &[Trace]) -> Grid<[u8; 3]> {
    let (w, h) = (ortho.width().max(1), ortho.height().max(1));
    let scale = PANEL_PX as f64 / w as f64;
    let top_h = ((h as f64 * scale).round() as usize).max(1);
    let mut pic = Grid::filled(PANEL_PX, top_h + PLOT_PX, [24u8, 24, 24]);
    let band = |b: usize, c: usize, r: usize| {
        let g = &ortho.bands[b.min(ortho.bands.len().saturating_sub(1))];
        (*g.get(c.min(g.width - 1), r.min(g.height - 1)) * 0.7).clamp(0.0, 255.0) as u8
    };
    if !ortho.bands.is_empty() {
        for r in 0..top_h {
            for c in 0..PANEL_PX {
                let (sc, sr) = ((c as f64 / scale) as usize, (r as f64 / scale) as usize);
                *pic.get_mut(c, r) = [band(0, sc, sr), band(1, sc, sr), band(2, sc, sr)];
            }
        }
    }
    let to_px = |p: &Pose2| ortho.georef.transform.invert(p.e, p.n).map(|(c, r)| (c * scale, r * scale));
    let truth_opt: Vec<Option<Pose2>> = truth.iter().copied().map(Some).collect();
    for (colour, poses) in
        std::iter::once(([255, 255, 255], truth_opt.as_slice())).chain(traces.iter().map(|t| (t.colour, t.poses)))
    {
        let pts: Vec<Option<(f64, f64)>> = poses.iter().map(|p| p.as_ref().and_then(to_px)).collect();
        polyline(&mut pic, &pts, colour, 0, top_h);
    }
    error_panel(&mut pic, top_h, truth, traces);
    pic
}

/// A round grid step for an axis of `max` (1, 2 or 5 times a power of ten, 3-8 lines).
pub fn grid_step(max: f64) -> f64 {
    let raw = (max / 5.0).max(1e-9);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|s| *s >= raw).unwrap_or(10.0 * p)
}

fn error_panel(pic: &mut Grid<[u8; 3]>, top: usize, truth: &[Pose2], traces: &[Trace]) {
    let mut dist = vec![0.0; truth.len()];
    for k in 1..truth.len() {
        dist[k] = dist[k - 1] + truth[k].distance(&truth[k - 1]);
    }
    let total = dist.last().copied().unwrap_or(0.0).max(1e-9);
    let err = |t: &Trace, k: usize| t.poses.get(k).copied().flatten().map(|p| p.distance(&truth[k]));
    let max_err = traces
        .iter()
        .flat_map(|t| (0..truth.len()).filter_map(move |k| err(t, k)))
        .filter(|e| e.is_finite())
        .fold(0.0f64, f64::max)
        .max(0.5);
    let (x0, y0, w, h) = (40.0, top as f64 + 10.0, PANEL_PX as f64 - 50.0, PLOT_PX as f64 - 24.0);
    let step = grid_step(max_err);
    let mut g = 0.0;
    while g <= max_err {
        let y = y0 + h * (1.0 - g / max_err);
        polyline(pic, &[Some((x0, y)), Some((x0 + w, y))], [70, 70, 70], top, pic.height);
        let decimals = if step < 1.0 { 1 } else { 0 };
        text(pic, 2, (y as usize).saturating_sub(5), &format!("{g:.decimals$}m"));
        g += step;
    }
    let bottom = (y0 + h) as usize + 1;
    text(pic, x0 as usize, bottom, "0m");
    let end = format!("{total:.0}m");
    text(pic, (x0 + w) as usize - 8 * end.len(), bottom, &end);
    for t in traces {
        let pts: Vec<Option<(f64, f64)>> = (0..truth.len())
            .map(|k| {
                err(t, k).filter(|e| e.is_finite()).map(|e| (x0 + w * dist[k] / total, y0 + h * (1.0 - e / max_err)))
            })
            .collect();
        polyline(pic, &pts, t.colour, top, pic.height);
    }
}

/// 3 x 5 glyphs of the characters the axes need, one row per 3 bits (top row first).
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        'm' => [0, 0, 7, 7, 5],
        _ => return None,
    })
}

/// Writes `s` in light grey with its top-left corner at pixel (`x`, `y`), 2 px per font
/// pixel, 8 px per character; characters without a glyph are skipped.
fn text(pic: &mut Grid<[u8; 3]>, x: usize, y: usize, s: &str) {
    for (i, c) in s.chars().enumerate() {
        let Some(rows) = glyph(c) else { continue };
        for (r, bits) in rows.iter().enumerate() {
            for b in 0..3 {
                if bits & (4 >> b) == 0 {
                    continue;
                }
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (px, py) = (x + 8 * i + 2 * b + dx, y + 2 * r + dy);
                    if px < pic.width && py < pic.height {
                        *pic.get_mut(px, py) = [200, 200, 200];
                    }
                }
            }
        }
    }
}

/// Draws the segments between consecutive present points, 2 px wide, clipped to rows
/// `r0..r1`.
fn polyline(pic: &mut Grid<[u8; 3]>, pts: &[Option<(f64, f64)>], colour: [u8; 3], r0: usize, r1: usize) {
    for w in pts.windows(2) {
        let (Some(a), Some(b)) = (w[0], w[1]) else { continue };
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4 * PANEL_PX);
        for i in 0..=n {
            let f = i as f64 / n as f64;
            let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                let (c, r) = ((x + dx).floor(), (y + dy).floor());
                if c >= 0.0 && (c as usize) < pic.width && r >= r0 as f64 && (r as usize) < r1 {
                    *pic.get_mut(c as usize, r as usize) = colour;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_steps_are_round_and_a_track_is_drawn_in_its_colour() {
        assert_eq!(grid_step(10.0), 2.0);
        assert_eq!(grid_step(0.7), 0.2);
        assert_eq!(grid_step(42.0), 10.0);
        let gt = crate::geo::GeoTransform::north_up(0.0, 100.0, 1.0, 1.0);
        let georef = crate::geo::GeoRef::new(gt, crate::geo::Crs::Utm { epsg: 32633, zone: 33, north: true }, 100, 100);
        let ortho = Raster {
            bands: vec![Grid::filled(100, 100, 110f32); 3],
            kind: crate::io::geotiff::SampleKind::U8,
            nodata: None,
            georef,
            path: std::path::PathBuf::new(),
            height: None,
        };
        let truth: Vec<Pose2> = (0..50).map(|k| Pose2::new(10.0 + k as f64, 50.0, 0.0)).collect();
        let off: Vec<Option<Pose2>> = truth.iter().map(|p| Some(Pose2::new(p.e, p.n + 5.0, 0.0))).collect();
        let pic = run_picture(&ortho, &truth, &[Trace { colour: [255, 0, 0], poses: &off }]);
        let red = pic.data.iter().filter(|v| **v == [255, 0, 0]).count();
        let white = pic.data.iter().filter(|v| **v == [255, 255, 255]).count();
        assert!(red > 400 && white > 400, "red {red} white {white}");
        // The error axis is labelled: its grid labels are drawn in the left margin.
        let labels = (0..40)
            .flat_map(|c| (0..pic.height).map(move |r| (c, r)))
            .filter(|&(c, r)| *pic.get(c, r) == [200, 200, 200]);
        assert!(labels.count() > 50, "no axis labels");
    }
}
