//! The fan-out of `deploy/` on real engines, each on a generated region: the Dask script on a
//! `LocalCluster` of 4 workers (8 x 8 tiles), the Slurm scripts on a one-node Slurm cluster
//! started here (4 x 4 tiles), and the Kubernetes Indexed Jobs, checked against the official
//! client's API models, their pods run once per completion index with the command and
//! environment the manifests give them (4 x 4 tiles; there is no cluster here).
//! Each gives the trees of one `canopus crowns` over the mosaic: within a pixel, none lost,
//! none doubled.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use canopus::io::maps::read_constellation;
use canopus::map::Constellation;
use common::region::{compare, ok, TestRegion};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Asserts the region's map holds the whole-image run's trees, one to one within a pixel.
fn assert_same_trees(what: &str, region: &Constellation, whole: &Constellation, px: f64) {
    let (matched, extra, lost) = compare(region, whole, px);
    eprintln!("{what}: {matched} of {} trees within 1 px, {extra} extra, {lost} lost", whole.trees.len());
    assert!(whole.trees.len() > 100, "{what}: only {} trees", whole.trees.len());
    assert_eq!(
        (extra, lost),
        (0, 0),
        "{what}: {} region trees, {} whole-image trees",
        region.trees.len(),
        whole.trees.len()
    );
}

#[test]
fn dask_local_cluster_of_4_workers_maps_a_64_tile_region() {
    let Some(python) = common::python_with("distributed") else { return };
    let dir = tempfile::tempdir().unwrap();
    let r = TestRegion::new(dir.path(), 400, 5, 8);
    let whole = r.whole(dir.path());
    let region = dir.path().join("region.gpkg");
    let out = ok(Command::new(python)
        .arg(repo("deploy/dask/map_region.py"))
        .arg("--manifest")
        .arg(&r.json)
        .arg("--out")
        .arg(dir.path().join("parts"))
        .arg("--region")
        .arg(&region)
        .args(["--workers", "4", "--canopus", env!("CARGO_BIN_EXE_canopus")]));
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    eprintln!("dask: {summary}");
    assert_eq!(summary["tiles"], 64);
    assert_eq!(summary["workers"], 4);
    assert!(region.with_extension("idx").is_file());
    assert_same_trees("dask, 64 tiles", &read_constellation(&region).unwrap(), &whole, r.pixel_m());
}

#[test]
fn dask_script_names_a_failing_tile() {
    let Some(python) = common::python_with("distributed") else { return };
    let dir = tempfile::tempdir().unwrap();
    let r = TestRegion::new(dir.path(), 100, 2, 2);
    // A tile that turns unreadable after the manifest was checked: a truncated file.
    let bad = &r.tiles[3].1;
    let bytes = std::fs::read(bad).unwrap();
    let mut cmd = Command::new(python);
    cmd.arg(repo("deploy/dask/map_region.py"))
        .arg("--manifest")
        .arg(&r.csv)
        .arg("--out")
        .arg(dir.path().join("parts"))
        .arg("--region")
        .arg(dir.path().join("region.gpkg"))
        .args(["--workers", "2", "--canopus", env!("CARGO_BIN_EXE_canopus")]);
    std::fs::write(bad, &bytes[..bytes.len() / 2]).unwrap();
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("map_region:") && err.contains("r1c1.tif"), "{err}");
    assert!(!dir.path().join("region.gpkg").exists());
}

/// A one-node Slurm cluster under `dir`, stopped when dropped.
struct Slurm {
    dir: PathBuf,
    conf: String,
}

impl Slurm {
    fn start(dir: &Path) -> Slurm {
        let out = ok(Command::new(repo("scripts/slurm_local.sh")).arg("start").arg(dir));
        let conf = out.trim().strip_prefix("export SLURM_CONF=").expect("SLURM_CONF line").to_string();
        Slurm { dir: dir.to_path_buf(), conf }
    }

    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Waits until job `id` has left the queue; fails with the queue and the logs when it
    /// does not within `limit` or waits on a dependency that can never be met.
    fn wait(&self, id: &str, limit: Duration, logs: &Path) {
        let t0 = Instant::now();
        loop {
            let q = ok(self.command("squeue").args(["-h", "-o", "%i %T %r"]));
            if !q.lines().any(|l| l.starts_with(id)) {
                return;
            }
            if q.contains("DependencyNeverSatisfied") || t0.elapsed() > limit {
                let mut all = String::new();
                for e in std::fs::read_dir(logs).unwrap().flatten() {
                    all += &format!(
                        "{}:\n{}\n",
                        e.path().display(),
                        std::fs::read_to_string(e.path()).unwrap_or_default()
                    );
                }
                panic!("slurm job {id} did not finish:\n{q}\n{all}");
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        let _ = Command::new(repo("scripts/slurm_local.sh")).arg("stop").arg(&self.dir).status();
    }
}

#[test]
fn slurm_job_arrays_map_a_region() {
    for t in ["slurmctld", "slurmd", "munged", "sbatch"] {
        if common::tool(t).is_none() {
            return;
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let r = TestRegion::new(dir.path(), 200, 3, 4);
    let whole = r.whole(dir.path());
    let slurm = Slurm::start(&dir.path().join("slurm"));
    let (parts, region) = (dir.path().join("parts"), dir.path().join("region.gpkg"));
    let out = ok(slurm
        .command(repo("deploy/slurm/map_region.sh"))
        .arg(&r.csv)
        .arg(&parts)
        .arg(&region)
        .env("CANOPUS", env!("CARGO_BIN_EXE_canopus"))
        .env("SBATCH_EXTRA", "--cpus-per-task=1 --mem=1G"));
    eprintln!("{out}");
    assert_eq!(out.lines().filter(|l| l.contains("(16 tasks)")).count(), 3, "{out}");
    let merge = out.lines().find_map(|l| l.strip_prefix("merge: job ")).unwrap().split(' ').next().unwrap();
    slurm.wait(merge, Duration::from_secs(600), &parts.join("logs"));
    assert!(region.is_file(), "no region map; logs in {}", parts.join("logs").display());
    let logs = std::fs::read_dir(parts.join("logs")).unwrap().count();
    assert_eq!(logs, 3 * 16 + 1, "one log per task and one for the merge");
    assert_same_trees("slurm, 16 tiles", &read_constellation(&region).unwrap(), &whole, r.pixel_m());
}

#[test]
fn kubernetes_indexed_jobs_map_a_region() {
    let Some(python) = common::python_with("kubernetes") else { return };
    let dir = tempfile::tempdir().unwrap();
    let r = TestRegion::new(dir.path(), 200, 3, 4);
    let whole = r.whole(dir.path());
    // The manifests as the script applies them, for pods that mount the data at /data, checked
    // against the official client's V1Job model (a field it does not know is an error).
    let yaml = ok(Command::new(repo("deploy/kubernetes/map_region.sh"))
        .args(["16", "/data/tiles.csv", "/data/parts", "/data/region.gpkg", "canopus:test", "4"])
        .env("RENDER_ONLY", "1"));
    let jobs = dir.path().join("jobs.yaml");
    std::fs::write(&jobs, &yaml).unwrap();
    let check = |path: &Path| Command::new(&python).arg(repo("scripts/check_k8s_jobs.py")).arg(path).output().unwrap();
    let typo = dir.path().join("typo.yaml");
    std::fs::write(&typo, yaml.replace("completionMode:", "completionMod:")).unwrap();
    let o = check(&typo);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("unknown field .spec.completionMod"), "{err}");
    let o = check(&jobs);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json = String::from_utf8(o.stdout).unwrap();
    let docs: Vec<serde_json::Value> = serde_json::from_str(&json).unwrap();
    assert_eq!(docs.len(), 4, "three passes and the merge");
    let data = dir.path();
    for (doc, pass) in docs.iter().zip(["grey", "sums", "crowns", "merge"]) {
        assert_eq!(doc["kind"], "Job");
        assert_eq!(doc["metadata"]["name"], format!("canopus-{pass}"));
        let spec = &doc["spec"];
        let pod = &spec["template"]["spec"];
        assert_eq!(pod["restartPolicy"], "Never");
        let container = &pod["containers"][0];
        assert_eq!(container["image"], "canopus:test");
        let command: Vec<String> = container["command"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().replace("/data", data.to_str().unwrap()))
            .collect();
        assert_eq!(command[0], "canopus");
        let indices = if pass == "merge" {
            0..1
        } else {
            assert_eq!(spec["completionMode"], "Indexed");
            assert_eq!(spec["completions"], 16);
            assert_eq!(spec["parallelism"], 4);
            0..16
        };
        // Each pod: the container's command with the index Kubernetes gives it.
        for i in indices {
            let mut c = Command::new(env!("CARGO_BIN_EXE_canopus"));
            c.args(&command[1..]).env_remove("SLURM_ARRAY_TASK_ID").env("JOB_COMPLETION_INDEX", i.to_string());
            for e in container["env"].as_array().into_iter().flatten() {
                c.env(e["name"].as_str().unwrap(), e["value"].as_str().unwrap());
            }
            ok(&mut c);
        }
    }
    let region = read_constellation(&data.join("region.gpkg")).unwrap();
    assert_same_trees("kubernetes, 16 tiles", &region, &whole, r.pixel_m());
}
