//! Crash consistency: `calibrate` and `capture` on a small replayed session, and `calibrate`
//! through an external-command camera, killed with SIGKILL at random instants (a seeded RNG),
//! then run again to the end: the products must be byte-identical to an uninterrupted run's
//! and the journal must record every frame exactly once. `PENUMBRA_CRASH_TRIALS` sets the trial
//! count (default 12, for CI; 200 or more for a nightly run, docs/reliability.md),
//! `PENUMBRA_CRASH_SEED` the seed (default 17).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};

mod common;
use common::{bin, journal_frames, run_ok, same_files, tmp, CALIBRATION_PRODUCTS, TINY_RIG};

/// A replayed session of 16 impulse frames (4 x 4 scene cells), PNG frames of 160 x 120.
fn small_session(dir: &Path) -> PathBuf {
    let rig = dir.join("rig.json");
    std::fs::write(&rig, TINY_RIG.replace(r#""cells":[8,8]"#, r#""cells":[4,4]"#)).unwrap();
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/two-squares.scene.json");
    let sess = dir.join("sess");
    run_ok(bin().args(["simulate-session", "--rig"]).arg(&rig).arg("--scene").arg(&scene).args(["--raw", "png", "--camera", "160x120", "--out"]).arg(&sess));
    sess
}

/// The same session driven "live": an external-command camera that copies the recorded frame
/// and a display command that does nothing.
fn live_session(dir: &Path, sess: &Path) -> PathBuf {
    let live = dir.join("live");
    std::fs::create_dir_all(&live).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(sess.join("session.json")).unwrap()).unwrap();
    m["camera"]["backend"] = "command".into();
    m["camera"]["command"] = format!("cp {}/{{file}} {{path}}", sess.display()).into();
    m["display"] = serde_json::json!({"backend": "command", "command": "true"});
    std::fs::write(live.join("session.json"), serde_json::to_string_pretty(&m).unwrap()).unwrap();
    live
}

/// One way of running the session: the command and its products.
struct Kind {
    name: &'static str,
    command: Box<dyn Fn(&Path) -> Command>,
    products: &'static [&'static str],
    report: &'static str,
}

fn kinds(sess: &Path, live: &Path) -> Vec<Kind> {
    let replay = |command: &'static str, sess: PathBuf| move |out: &Path| {
        let mut c = bin();
        c.arg(command).arg("--session").arg(&sess).arg("--replay").arg(&sess).arg("--out").arg(out);
        c
    };
    let live = live.to_path_buf();
    let calibration = CALIBRATION_PRODUCTS;
    vec![
        Kind { name: "calibrate (replay)", command: Box::new(replay("calibrate", sess.into())), products: calibration, report: "calibration.json" },
        Kind { name: "capture (replay)", command: Box::new(replay("capture", sess.into())), products: &["observation.npy", "wall-mask.npy", "observation.png"], report: "capture.json" },
        Kind {
            name: "calibrate (command camera)",
            command: Box::new(move |out: &Path| {
                let mut c = bin();
                c.args(["calibrate", "--session"]).arg(&live).arg("--out").arg(out);
                c
            }),
            products: calibration,
            report: "calibration.json",
        },
    ]
}

/// A report without its run time (the one field that differs between runs).
fn report(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("seconds");
    v
}

/// Asserts that `out` holds the products of `reference`, byte for byte, and a journal that
/// records the reference's frames, each once.
fn same_as(kind: &Kind, out: &Path, reference: &Path, what: &str) {
    same_files(out, reference, kind.products, &format!("({}) {what}", kind.name));
    assert_eq!(report(&out.join(kind.report)), report(&reference.join(kind.report)), "{}: {} differs {what}", kind.name, kind.report);
    let mut frames = journal_frames(out);
    let n = frames.len();
    frames.sort();
    frames.dedup();
    assert_eq!(frames.len(), n, "{}: a frame journaled twice {what}", kind.name);
    let mut want = journal_frames(reference);
    want.sort();
    assert_eq!(frames, want, "{}: frames lost {what}", kind.name);
}

/// Runs the command `make` gives to its end. A run killed while it was starting a camera
/// command can leave that child, between its fork and its exec, holding the folder's lock for
/// an instant: such a refusal is counted in `waits` and the run tried again (up to 5 s).
fn resume(make: &mut dyn FnMut() -> Command, waits: &mut usize) {
    for _ in 0..50 {
        let out = make().output().unwrap();
        if out.status.success() {
            return;
        }
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("another penumbra run holds this folder"), "{err}");
        *waits += 1;
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("the folder stayed locked for 5 s after its run was killed");
}

#[test]
fn sessions_killed_at_random_instants_resume_to_identical_products() {
    let trials: usize = std::env::var("PENUMBRA_CRASH_TRIALS").ok().and_then(|v| v.parse().ok()).unwrap_or(12);
    let seed: u64 = std::env::var("PENUMBRA_CRASH_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(17);
    let dir = tmp("crash");
    let sess = small_session(&dir);
    let live = live_session(&dir, &sess);
    let kinds = kinds(&sess, &live);
    // Uninterrupted runs: the references, and how long a run takes (the shorter of two, the
    // first paying for cold caches; kills land within it).
    let references: Vec<(PathBuf, Duration)> = kinds
        .iter()
        .enumerate()
        .map(|(k, kind)| {
            let took = |out: &Path| {
                let t = Instant::now();
                run_ok(&mut (kind.command)(out));
                t.elapsed()
            };
            let r = dir.join(format!("reference-{k}"));
            let (first, second) = (took(&r), took(&dir.join(format!("timing-{k}"))));
            (r, first.min(second))
        })
        .collect();
    same_as(&kinds[2], &references[2].0, &references[0].0, "between the command camera and the replay");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut kills, mut ended_first, mut lock_waits) = (vec![0usize; kinds.len()], 0usize, 0usize);
    for trial in 0..trials {
        let k = trial % kinds.len();
        let (kind, (reference, took)) = (&kinds[k], &references[k]);
        let out = dir.join(format!("trial-{trial}"));
        // One or two kills, each at a uniform instant of an uninterrupted run's time.
        for _ in 0..rng.random_range(1..=2) {
            let mut child = (kind.command)(&out).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
            std::thread::sleep(took.mul_f64(rng.random_range(0.0..1.0)));
            if child.try_wait().unwrap().is_some() {
                ended_first += 1;
            } else {
                child.kill().unwrap();
                kills[k] += 1;
            }
            child.wait().unwrap();
        }
        resume(&mut || (kind.command)(&out), &mut lock_waits);
        same_as(kind, &out, reference, &format!("after trial {trial} (seed {seed})"));
        std::fs::remove_dir_all(&out).unwrap();
    }
    let names: Vec<String> = kinds.iter().zip(&kills).map(|(k, n)| format!("{} {n}", k.name)).collect();
    eprintln!("{trials} trials (seed {seed}): {} SIGKILLs ({}), {ended_first} runs ended before their kill, {lock_waits} reruns found the folder still locked for an instant; 0 lost or duplicated frames, products identical", kills.iter().sum::<usize>(), names.join(", "));
    assert!(kills.iter().sum::<usize>() * 2 >= trials, "too few kills landed: {kills:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_interrupted_capture_resumes_without_capturing_a_frame_twice() {
    let dir = tmp("capture-resume");
    let sess = small_session(&dir);
    let live = live_session(&dir, &sess);
    let kinds = kinds(&sess, &live);
    let capture = &kinds[1];
    let reference = dir.join("reference");
    run_ok(&mut (capture.command)(&reference));
    let total = journal_frames(&reference).len();
    assert!(total >= 4, "{total} capture-stage frames");
    let out = dir.join("cap");
    let first = (capture.command)(&out).env("PENUMBRA_ABORT_AFTER_FRAMES", "2").output().unwrap();
    assert!(!first.status.success(), "the abort hook did not fire");
    assert_eq!(journal_frames(&out).len(), 2);
    assert!(!out.join("observation.npy").exists());
    let resumed = run_ok(&mut (capture.command)(&out));
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(err.contains(&format!("capture frames: 2 of {total} frames are in the journal already; capturing the other {}", total - 2)), "{err}");
    same_as(capture, &out, &reference, "after the resumed capture");
    std::fs::remove_dir_all(&dir).ok();
}
