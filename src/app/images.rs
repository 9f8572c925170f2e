//! Rasters and stage grids as egui images, colour maps, and a small texture cache.

use egui::{Color32, ColorImage, TextureHandle, TextureOptions};

use crate::io::geotiff::Raster;
use crate::raster::Grid;

/// `[lo, hi]` of the finite values (`(0, 1)` when there are none).
pub fn finite_range(v: impl Iterator<Item = f32>) -> (f32, f32) {
    let (lo, hi) = v.filter(|x| x.is_finite()).fold((f32::MAX, f32::MIN), |(a, b), x| (a.min(x), b.max(x)));
    if lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}

/// A perceptual-ish colour ramp (dark blue -> green -> yellow) for t in 0..=1.
pub fn ramp(t: f32) -> Color32 {
    let t = t.clamp(0.0, 1.0);
    let stops: [(f32, [f32; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let k = stops.iter().position(|s| s.0 >= t).unwrap_or(4).max(1);
    let (t0, a) = stops[k - 1];
    let (t1, b) = stops[k];
    let f = (t - t0) / (t1 - t0);
    let c = |i: usize| (a[i] + (b[i] - a[i]) * f) as u8;
    Color32::from_rgb(c(0), c(1), c(2))
}

/// A stable pseudo-random colour per label (0 = black background).
pub fn label_colour(label: u32) -> Color32 {
    if label == 0 {
        return Color32::BLACK;
    }
    let h = label.wrapping_mul(2_654_435_761);
    Color32::from_rgb(64 + (h >> 24) as u8 % 192, 64 + (h >> 16) as u8 % 192, 64 + (h >> 8) as u8 % 192)
}

/// The raster as an image: RGB bands, or band 0 through the colour ramp.
pub fn raster_image(r: &Raster) -> ColorImage {
    let (w, h) = (r.width(), r.height());
    if r.bands.len() >= 3 {
        let s = 255.0 / r.kind.full_scale();
        let px = (0..w * h)
            .map(|i| {
                let c = |b: usize| (r.bands[b].data[i] * s).clamp(0.0, 255.0) as u8;
                Color32::from_rgb(c(0), c(1), c(2))
            })
            .collect();
        return ColorImage::new([w, h], px);
    }
    scalar_image(&r.bands[0])
}

/// A float grid through the colour ramp (NaN transparent).
pub fn scalar_image(g: &Grid<f32>) -> ColorImage {
    let (lo, hi) = finite_range(g.data.iter().copied().filter(|v| *v < f32::MAX));
    let span = (hi - lo).max(1e-6);
    let px = g
        .data
        .iter()
        .map(|v| if v.is_finite() && *v < f32::MAX { ramp((v - lo) / span) } else { Color32::TRANSPARENT })
        .collect();
    ColorImage::new([g.width, g.height], px)
}

/// A float grid in grey levels.
pub fn grey_image(g: &Grid<f32>) -> ColorImage {
    let (lo, hi) = finite_range(g.data.iter().copied());
    let span = (hi - lo).max(1e-6);
    let px = g
        .data
        .iter()
        .map(|v| if v.is_finite() { Color32::from_gray((((v - lo) / span) * 255.0) as u8) } else { Color32::BLACK })
        .collect();
    ColorImage::new([g.width, g.height], px)
}

/// A mask: white where true.
pub fn mask_image(g: &Grid<bool>) -> ColorImage {
    let px = g.data.iter().map(|b| if *b { Color32::WHITE } else { Color32::BLACK }).collect();
    ColorImage::new([g.width, g.height], px)
}

/// Labels in random colours.
pub fn labels_image(g: &Grid<u32>) -> ColorImage {
    let px = g.data.iter().map(|l| label_colour(*l)).collect();
    ColorImage::new([g.width, g.height], px)
}

/// One texture, rebuilt when its key changes.
#[derive(Default)]
pub struct TextureCache {
    key: Option<(u64, u32)>,
    tex: Option<TextureHandle>,
}

impl TextureCache {
    /// The texture for `key`, built by `make` when the key differs from the cached one.
    pub fn get(
        &mut self,
        ctx: &egui::Context,
        name: &str,
        key: (u64, u32),
        make: impl FnOnce() -> Option<ColorImage>,
    ) -> Option<&TextureHandle> {
        if self.key != Some(key) {
            self.key = Some(key);
            self.tex = make().map(|img| ctx.load_texture(name, img, TextureOptions::NEAREST));
        }
        self.tex.as_ref()
    }
}
