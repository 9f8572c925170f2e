//! Resuming the overhead pipeline from the first changed stage gives exactly what a full run
//! with the new params gives, on the real OSBS_029 tile, for a change at every stage.

mod common;

use canopus::overhead::green::Index;
use canopus::overhead::resume::{first_changed, resume, Stage};
use canopus::overhead::{run, CrownParams, CrownStages, GreenParams};

/// A change of one parameter.
type Edit = Box<dyn Fn(&mut CrownParams)>;

fn same(a: &CrownStages, b: &CrownStages) {
    assert_eq!(a.mask, b.mask);
    assert_eq!(a.cleaned, b.cleaned);
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.markers, b.markers);
    assert_eq!(a.crowns, b.crowns);
    assert_eq!(a.constellation, b.constellation);
}

#[test]
fn resume_equals_a_full_run_for_a_change_at_every_stage() {
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let r = canopus::io::geotiff::read_raster(&tif).unwrap();
    let base = CrownParams::default();
    let prev = run(&r, &base).unwrap();
    let edits: Vec<(Stage, Edit)> = vec![
        (Stage::Index, Box::new(|p| p.green = GreenParams::of(Index::Exg))),
        (Stage::Green, Box::new(|p| p.green.threshold += 8.0)),
        (Stage::Blur, Box::new(|p| p.blur.sigma_m *= 2.0)),
        (Stage::Binary, Box::new(|p| p.binary.level += 0.1)),
        (Stage::Watershed, Box::new(|p| p.watershed.min_separation_m *= 1.5)),
        (Stage::Merge, Box::new(|p| p.merge.min_solidity *= 0.8)),
        (Stage::Classify, Box::new(|p| p.classify.max_eccentricity *= 0.7)),
    ];
    for (stage, edit) in edits {
        let mut p = base.clone();
        edit(&mut p);
        assert_eq!(first_changed(&base, &p), Some(stage));
        let resumed = resume(&r, &p, &prev, stage).unwrap();
        let full = run(&r, &p).unwrap();
        same(&resumed, &full);
        // The times are those of the stages run again: fewer than a full run's, classify last.
        let names: Vec<&str> = resumed.times.stages.iter().map(|s| s.0).collect();
        let fewer = stage == Stage::Index || names.len() < full.times.stages.len();
        assert!(fewer && names.last() == Some(&"classify"), "{names:?}");
        if stage == Stage::Classify {
            assert_eq!(names, ["classify"]);
        }
    }
    assert_eq!(first_changed(&base, &base), None);
}
