//! A constellation map from an orthophoto, and a stem CSV localized against it without a
//! prior: the README's library program.
//!
//! `cargo run --release --example map_and_fix -- ../shared/data/DeepForest/OSBS_029.tif stems.csv`
//! (a stem CSV has `x,y` columns in metres, robot frame; `canopus stems` writes one).
use std::path::Path;

use canopus::{crowns, read_stems, Fix, Localizer, Overhead};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [ortho, stems] = args.as_slice() else { return Err("usage: map_and_fix ORTHO.tif STEMS.csv".into()) };
    let (trees, fix) = map_and_fix(ortho.as_ref(), stems.as_ref())?;
    println!("{trees} map trees; {}", serde_json::to_string(&fix)?);
    Ok(())
}

/// The map's tree count and the fix.
pub fn map_and_fix(ortho: &Path, stems: &Path) -> canopus::Result<(usize, Fix)> {
    let map = crowns(Overhead::File(ortho), &Default::default(), &Default::default())?.constellation;
    let fix = Localizer::new(&map, &Default::default())?.localize(&read_stems(stems)?, None);
    Ok((map.trees.len(), fix))
}
