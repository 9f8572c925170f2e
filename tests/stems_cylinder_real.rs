//! The cylinder fit (`fit: cylinder`) on real scans against the circle fit: the same stems,
//! most with a cylinder, whose axis at breast height stays near the circle's centre.

mod common;

use canopus::io::cloud::read_cloud;
use canopus::lidar::{self, cylinder::StemFit, StemParams};

fn compare(rel: &str) -> Option<()> {
    let cloud = read_cloud(&common::data_file(rel)?).unwrap();
    let circle = lidar::run(&cloud, &StemParams::default()).unwrap();
    let p = StemParams { fit: StemFit::Cylinder, ..Default::default() };
    let cyl = lidar::run(&cloud, &p).unwrap();
    let (a, b) = (&circle.stems.stems, &cyl.stems.stems);
    assert_eq!(a.len(), b.len(), "{rel}: the cylinder fit keeps every stem");
    assert_eq!(cyl.cylinders.len(), b.len(), "{rel}");
    let leans = lidar::stem_leans(&cyl);
    let fitted = leans.iter().flatten().count();
    let moved: Vec<f64> = a.iter().zip(b).map(|(s, t)| (s.x - t.x).hypot(s.y - t.y)).collect();
    let mut sorted = moved.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    println!(
        "{rel}: {} stems, {fitted} cylinders, centre shift median {:.3} m max {:.3} m, leans {:?}",
        b.len(),
        median,
        sorted.last().unwrap(),
        leans.iter().flatten().map(|l| (l.0 * 10.0).round() / 10.0).collect::<Vec<_>>()
    );
    assert!(fitted * 3 >= b.len() * 2, "{rel}: only {fitted} of {} stems got a cylinder", b.len());
    assert!(median < 0.05, "{rel}: median centre shift {median}");
    for ((s, t), l) in a.iter().zip(b).zip(&leans) {
        if let Some((lean, _)) = l {
            assert!(*lean < p.cylinder.max_lean_deg, "{rel}: lean {lean}");
            assert!(
                (t.radius_m / s.radius_m - 1.0).abs() < 0.5,
                "{rel}: radius {} vs circle {}",
                t.radius_m,
                s.radius_m
            );
        } else {
            assert_eq!((s.x, s.y), (t.x, t.y), "{rel}: a stem without a cylinder keeps its circle");
        }
    }
    Some(())
}

#[test]
fn pine_plot_cylinders_agree_with_the_circles() {
    compare("TreeLS/pine_plot.laz");
}

#[test]
fn tls_clip_cylinders_agree_with_the_circles() {
    compare("spanner/TLS_Clip.laz");
}
