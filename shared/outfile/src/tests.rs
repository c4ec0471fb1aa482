//! The rules, on real files: what is written, what is refused, and that nothing but the
//! module's own temporary files is ever removed.

use super::*;
use std::os::unix::fs::PermissionsExt;

/// A scratch directory of this test, removed at the end.
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("minslip-outfile-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        Self(p)
    }

    fn join(&self, n: &str) -> PathBuf {
        self.0.join(n)
    }

    /// The directory's entries, sorted (temporary files included).
    fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| format!("<{e}>"))
}

#[test]
fn a_new_file_appears_whole_at_the_commit_only() {
    let s = Scratch::new("new");
    let target = s.join("report.json");
    let mut f = Rules::default()
        .create(&target)
        .unwrap_or_else(|e| panic!("{e}"));
    f.write_all(b"first half ")
        .unwrap_or_else(|e| panic!("{e}"));
    // Written but not committed: the target does not exist; one hidden temporary beside it.
    assert!(!target.exists());
    let tmp = s.entries();
    assert!(
        tmp.len() == 1 && tmp[0].starts_with(".report.json.") && tmp[0].ends_with(".tmp"),
        "{tmp:?}"
    );
    f.write_all(b"second half")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(f.commit().ok(), Some(target.clone()));
    assert_eq!(read(&target), "first half second half");
    assert_eq!(s.entries(), vec!["report.json".to_string()]);
    // New files get 0666 less the umask, as File::create makes them (never tempfile's 0600).
    let mode = std::fs::metadata(&target).map_or(0, |m| m.permissions().mode()) & 0o777;
    let umask = {
        // SAFETY: umask only swaps the process' mask; set back at once.
        let old = unsafe { libc::umask(0o022) };
        unsafe { libc::umask(old) };
        old as u32
    };
    assert_eq!(mode, 0o666 & !umask, "{mode:o}");
}

#[test]
fn an_error_before_the_commit_leaves_the_target_as_it_was() {
    let s = Scratch::new("drop");
    let target = s.join("out.csv");
    std::fs::write(&target, "the user's data").unwrap_or_else(|e| panic!("{e}"));
    let mut f = Rules::force(true)
        .create(&target)
        .unwrap_or_else(|e| panic!("{e}"));
    f.write_all(b"half a csv").unwrap_or_else(|e| panic!("{e}"));
    drop(f);
    assert_eq!(read(&target), "the user's data");
    assert_eq!(s.entries(), vec!["out.csv".to_string()]);
}

#[test]
fn an_existing_file_is_replaced_only_when_asked() {
    let s = Scratch::new("exists");
    let target = s.join("run.mcap");
    std::fs::write(&target, "the first run's").unwrap_or_else(|e| panic!("{e}"));
    let refused = Rules::default().write(&target, b"the second run's");
    match refused {
        Err(e @ OutFileError::Exists { .. }) => {
            assert!(e.to_string().contains("--force"), "{e}");
            assert!(e.to_string().contains("run.mcap"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(read(&target), "the first run's");
    assert_eq!(s.entries(), vec!["run.mcap".to_string()]);
    Rules::force(true)
        .write(&target, b"the second run's")
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(read(&target), "the second run's");
    assert_eq!(s.entries(), vec!["run.mcap".to_string()]);
}

#[test]
fn what_is_not_a_regular_file_is_never_written_over() {
    let s = Scratch::new("special");
    let dir = s.join("a-dir");
    std::fs::create_dir(&dir).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(dir.join("inside"), "kept").unwrap_or_else(|e| panic!("{e}"));
    let link = s.join("link");
    std::os::unix::fs::symlink(s.join("elsewhere"), &link).unwrap_or_else(|e| panic!("{e}"));
    for force in [false, true] {
        let r = Rules::force(force);
        for (p, kind) in [
            (dir.as_path(), "a directory"),
            (link.as_path(), "a symbolic link"),
            (Path::new("/dev/null"), "a character device"),
        ] {
            match r.write(p, b"x") {
                Err(OutFileError::NotRegular { kind: k, .. }) => assert_eq!(k, kind, "{p:?}"),
                other => panic!("{p:?} force {force}: {other:?}"),
            }
            match r.stream(p) {
                Err(OutFileError::NotRegular { .. }) => {}
                other => panic!("{p:?} force {force}: {other:?}"),
            }
        }
    }
    assert_eq!(read(&dir.join("inside")), "kept");
    assert!(std::fs::symlink_metadata(&link).is_ok_and(|m| m.file_type().is_symlink()));
    assert!(std::fs::symlink_metadata("/dev/null").is_ok_and(|m| m.file_type().is_char_device()));
    assert_eq!(s.entries(), vec!["a-dir".to_string(), "link".to_string()]);
}

#[test]
fn an_input_is_never_an_output_by_any_name() {
    let s = Scratch::new("input");
    let log = s.join("a.mslog");
    std::fs::write(&log, "the recorded log").unwrap_or_else(|e| panic!("{e}"));
    let hard = s.join("hard");
    std::fs::hard_link(&log, &hard).unwrap_or_else(|e| panic!("{e}"));
    let rules = Rules::force(true).input(&log);
    for p in [log.clone(), hard.clone(), s.0.join(".").join("a.mslog")] {
        match rules.create(&p) {
            Err(e @ OutFileError::SameAsInput { .. }) => {
                assert!(e.to_string().contains("same file as the input"), "{e}")
            }
            other => panic!("{p:?}: {other:?}"),
        }
    }
    assert_eq!(read(&log), "the recorded log");
}

#[test]
fn a_file_that_appears_meanwhile_is_not_overwritten() {
    let s = Scratch::new("race");
    let target = s.join("compare.csv");
    let mut f = Rules::default()
        .create(&target)
        .unwrap_or_else(|e| panic!("{e}"));
    f.write_all(b"ours").unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&target, "someone else's").unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(f.commit(), Err(OutFileError::Exists { .. })));
    assert_eq!(read(&target), "someone else's");
    assert_eq!(s.entries(), vec!["compare.csv".to_string()]);
}

#[test]
fn a_streamed_file_is_exclusive_or_replaced_at_once() {
    let s = Scratch::new("stream");
    let target = s.join("run.mslog");
    let mut f = Rules::default()
        .stream(&target)
        .unwrap_or_else(|e| panic!("{e}"));
    f.write_all(b"first").unwrap_or_else(|e| panic!("{e}"));
    drop(f);
    // Visible at once, under its own name.
    assert_eq!(read(&target), "first");
    assert!(matches!(
        Rules::default().stream(&target),
        Err(OutFileError::Exists { .. })
    ));
    assert_eq!(read(&target), "first");
    let mut g = Rules::force(true)
        .stream(&target)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(read(&target), "");
    g.write_all(b"second").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(read(&target), "second");
    assert_eq!(s.entries(), vec!["run.mslog".to_string()]);
}

#[test]
fn the_dash_is_standard_output() {
    assert_eq!(
        Rules::default().check(Path::new("-")).ok(),
        Some(Target::Stdout)
    );
    assert!(matches!(
        Rules::default().stream(Path::new("-")),
        Err(OutFileError::NotRegular { .. })
    ));
}

#[test]
fn room_is_what_is_left_after_the_reserve() {
    let here = std::env::temp_dir();
    let free = free_bytes(&here).unwrap_or(0);
    assert!(free > 0);
    assert!(room_for(&here, u64::MAX).is_err_and(|f| f > 0));
    if free > RESERVE_BYTES + 1024 {
        assert_eq!(room_for(&here, 1024), Ok(()));
    }
}

#[test]
fn an_error_names_the_target_not_the_temporary() {
    // A directory that cannot be written: the temporary cannot be made there.
    let s = Scratch::new("ro");
    let ro = s.join("ro");
    std::fs::create_dir(&ro).unwrap_or_else(|e| panic!("{e}"));
    std::fs::set_permissions(&ro, Permissions::from_mode(0o555)).unwrap_or_else(|e| panic!("{e}"));
    // Root writes anyway: then there is no error to look at.
    if let Err(e) = Rules::default().write(&ro.join("report.json"), b"x") {
        let text = e.to_string();
        assert!(
            text.contains("report.json") && !text.contains(".tmp"),
            "{text}"
        );
    }
    let gone = s.join("no-such-dir").join("out.csv");
    let e = Rules::default()
        .write(&gone, b"x")
        .err()
        .map(|e| e.to_string());
    let text = e.unwrap_or_default();
    assert!(
        text.contains("no-such-dir/out.csv")
            && text.contains("No such file")
            && !text.contains(".tmp"),
        "{text}"
    );
    let _ = std::fs::set_permissions(&ro, Permissions::from_mode(0o755));
}
