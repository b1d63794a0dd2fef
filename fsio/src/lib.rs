//! # tmnet-lite-fsio
//!
//! File access for the command-line tools (`tmnet-lite`, `tmnet-weights`) that is safe on hostile
//! input: the one implementation both binaries use. std only.
//!
//! * [`read_bounded`] is how a tool reads a file a user names: it follows symlinks, refuses anything
//!   that is not a regular file (a FIFO is never opened, so it cannot block; `/dev/zero` is never
//!   read, so it cannot grow without end), checks the size against a limit before reading, and
//!   reads at most `limit + 1` bytes, so a file that grows while it is read is caught too.
//! * [`first_clash`] (and [`same_file`]) tell whether an output would land on one of the inputs:
//!   paths are compared after [`resolve`] (`canonicalize`) and, on unix, by device and inode, so
//!   symlinks, other spellings and hard links all count as the same file.
//! * [`write_atomic`] writes through a temporary file in the target's directory, renamed over the
//!   target: a symlink at the target is replaced, never written through, and on any error the
//!   target is left as it was.
//!
//! The size limits are policy and stay with each tool (`cli/src/files.rs`,
//! `weights-tool/src/files.rs`); they are documented in `docs/security.md`. The errors carry
//! their parts ([`ReadErrorKind`], [`WriteErrorKind`]) so each tool can word and map them (exit
//! codes) as it always has.

use std::fmt;
use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Why a file was not read. Its [`Display`](fmt::Display) names the file:
/// `cannot read PATH: REASON`; [`ReadErrorKind`]'s alone gives the reason.
#[derive(Debug)]
pub struct ReadError {
    /// The path as given to [`read_bounded`].
    pub path: PathBuf,
    pub kind: ReadErrorKind,
}

/// What kept a file from being read.
#[derive(Debug)]
pub enum ReadErrorKind {
    /// Nothing exists at the path (after following symlinks).
    NotFound,
    /// It exists but is not a regular file: "a directory", "a FIFO (named pipe)", ... ([`describe`]).
    NotRegular(&'static str),
    /// Larger than the limit (`size` is `None` when the file grew past the limit while it was read).
    TooLarge { size: Option<u64>, limit: u64 },
    /// Any other I/O error (permissions, read errors, the buffer could not be allocated).
    Io(std::io::Error),
}

impl ReadErrorKind {
    /// True for [`ReadErrorKind::TooLarge`] (a limit error rather than a bad file).
    pub fn is_too_large(&self) -> bool {
        matches!(self, ReadErrorKind::TooLarge { .. })
    }
}

impl fmt::Display for ReadErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadErrorKind::NotFound => write!(f, "no such file"),
            ReadErrorKind::NotRegular(what) => write!(f, "not a regular file: it is {what}"),
            ReadErrorKind::TooLarge { size: Some(s), limit } => {
                write!(f, "the file is {s} bytes, above the limit of {limit} bytes ({})", human(*limit))
            }
            ReadErrorKind::TooLarge { size: None, limit } => {
                write!(f, "the file grew past the limit of {limit} bytes ({}) while it was read", human(*limit))
            }
            ReadErrorKind::Io(e) => write!(f, "cannot read: {e}"),
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.path.display();
        match &self.kind {
            // "cannot read" is already said once.
            ReadErrorKind::Io(e) => write!(f, "cannot read {p}: {e}"),
            kind => write!(f, "cannot read {p}: {kind}"),
        }
    }
}

// No `source()`: the message already includes the I/O error, and `{:#}` (anyhow) would repeat it.
impl std::error::Error for ReadError {}

/// `1073741824` -> "1 GiB", `268435456` -> "256 MiB", else "N bytes".
fn human(n: u64) -> String {
    if n >= 1 << 30 && n.is_multiple_of(1 << 30) {
        format!("{} GiB", n >> 30)
    } else if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else {
        format!("{n} bytes")
    }
}

/// What a file that is not a regular file is, in words: "a directory", "a FIFO (named pipe)",
/// "a character device", "a block device", "a socket", else "not a regular file".
pub fn describe(t: &fs::FileType) -> &'static str {
    if t.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
        if t.is_socket() {
            return "a socket";
        }
    }
    "not a regular file"
}

/// Read the regular file at `path` (symlinks followed), at most `limit` bytes.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let err = |kind| ReadError { path: path.to_path_buf(), kind };
    let io = |e: std::io::Error| err(if e.kind() == std::io::ErrorKind::NotFound { ReadErrorKind::NotFound } else { ReadErrorKind::Io(e) });
    // `metadata` follows symlinks and never opens the file: a FIFO is refused here, before an
    // `open` that would block until a writer appears.
    let meta = fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(err(ReadErrorKind::NotRegular(describe(&meta.file_type()))));
    }
    if meta.len() > limit {
        return Err(err(ReadErrorKind::TooLarge { size: Some(meta.len()), limit }));
    }
    let file = fs::File::open(path).map_err(io)?;
    // The path may have been replaced between the two calls: check what was actually opened.
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(err(ReadErrorKind::NotRegular(describe(&meta.file_type()))));
    }
    let mut bytes = Vec::new();
    let expect = usize::try_from(meta.len().min(limit)).unwrap_or(0);
    bytes
        .try_reserve_exact(expect)
        .map_err(|_| err(ReadErrorKind::Io(std::io::Error::new(std::io::ErrorKind::OutOfMemory, format!("cannot allocate {expect} bytes")))))?;
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(err(ReadErrorKind::TooLarge { size: None, limit }));
    }
    Ok(bytes)
}

/// Where `p` points: the canonical path of an existing file, else its canonical parent directory
/// joined with its file name (an output that does not exist yet); `None` if neither resolves.
pub fn resolve(p: &Path) -> Option<PathBuf> {
    if let Ok(c) = fs::canonicalize(p) {
        return Some(c);
    }
    let name = p.file_name()?;
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::canonicalize(parent).ok().map(|d| d.join(name))
}

/// What identifies a file: its resolved path ([`resolve`]) and, for an existing file on unix, its
/// device and inode (so hard links compare equal too).
#[derive(Debug, Clone, PartialEq, Eq)]
struct FileId {
    path: Option<PathBuf>,
    inode: Option<(u64, u64)>,
}

impl FileId {
    fn of(p: &Path) -> Self {
        #[cfg(unix)]
        let inode = {
            use std::os::unix::fs::MetadataExt;
            fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
        };
        #[cfg(not(unix))]
        let inode = None;
        FileId { path: resolve(p), inode }
    }

    /// True when both name the same file.
    fn same(&self, other: &FileId) -> bool {
        (self.path.is_some() && self.path == other.path) || (self.inode.is_some() && self.inode == other.inode)
    }
}

/// True when `a` and `b` are the same file: the same path after [`resolve`] (symlinks, `.` and
/// `..` followed; `b` need not exist yet), or, on unix, the same device and inode (hard links).
pub fn same_file(a: &Path, b: &Path) -> bool {
    FileId::of(a).same(&FileId::of(b))
}

/// The first of `writes` that is the same file ([`same_file`]) as one of `reads`, as indices
/// `(write, read)` (the first such read). Each path is resolved once, so a batch of thousands of
/// inputs stays linear.
pub fn first_clash<W, R>(writes: impl IntoIterator<Item = W>, reads: impl IntoIterator<Item = R>) -> Option<(usize, usize)>
where
    W: AsRef<Path>,
    R: AsRef<Path>,
{
    use std::collections::HashMap;
    let mut by_path: HashMap<PathBuf, usize> = HashMap::new();
    let mut by_inode: HashMap<(u64, u64), usize> = HashMap::new();
    for (i, r) in reads.into_iter().enumerate() {
        let id = FileId::of(r.as_ref());
        if let Some(p) = id.path {
            by_path.entry(p).or_insert(i);
        }
        if let Some(n) = id.inode {
            by_inode.entry(n).or_insert(i);
        }
    }
    writes.into_iter().enumerate().find_map(|(w, p)| {
        let id = FileId::of(p.as_ref());
        let hit = id.path.as_ref().and_then(|p| by_path.get(p)).or_else(|| id.inode.as_ref().and_then(|n| by_inode.get(n)));
        hit.map(|&r| (w, r))
    })
}

/// Why [`write_atomic`] failed; the target is as it was and no temporary file is left. Its
/// [`Display`](fmt::Display) names the file: `cannot write PATH: REASON`; [`WriteErrorKind`]'s
/// alone gives the reason.
#[derive(Debug)]
pub struct WriteError {
    /// The target path as given to [`write_atomic`].
    pub path: PathBuf,
    pub kind: WriteErrorKind,
}

/// What kept a file from being written.
#[derive(Debug)]
pub enum WriteErrorKind {
    /// The path has no file name (`/`, `..`).
    NotAFilePath,
    /// The target is a directory (or a symlink to one).
    IsDirectory,
    /// The temporary file could not be created in the target's directory.
    Create(std::io::Error),
    /// Writing the temporary file failed.
    Write(std::io::Error),
    /// Syncing the temporary file failed.
    Sync(std::io::Error),
    /// Renaming the temporary file over the target failed.
    Rename(std::io::Error),
}

impl fmt::Display for WriteErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WriteErrorKind::NotAFilePath => write!(f, "not a file path"),
            WriteErrorKind::IsDirectory => write!(f, "is a directory"),
            WriteErrorKind::Create(e) => write!(f, "cannot create a file in this directory: {e}"),
            WriteErrorKind::Write(e) => write!(f, "write failed: {e}"),
            WriteErrorKind::Sync(e) => write!(f, "sync failed: {e}"),
            WriteErrorKind::Rename(e) => write!(f, "cannot move the finished file into place: {e}"),
        }
    }
}

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.path.display();
        match &self.kind {
            WriteErrorKind::IsDirectory => write!(f, "cannot write {p}: it is a directory"),
            kind => write!(f, "cannot write {p}: {kind}"),
        }
    }
}

// No `source()`: the message already includes the I/O error, and `{:#}` (anyhow) would repeat it.
impl std::error::Error for WriteError {}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Write `bytes` to `path` atomically: a temporary file `.NAME.tmp-PID-N` in the same directory,
/// created with `create_new` (an existing file or link of that name is never opened), written,
/// synced, then renamed over `path`. A symlink at `path` is replaced, never written through; a
/// directory at `path` (or a symlink to one) is refused. On any error the temporary file is
/// removed and `path` is untouched. On unix the directory is synced after the rename too, so the
/// new name survives a crash; that last step is best effort (the target is already replaced, so
/// its failure is not reported).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let err = |kind| WriteError { path: path.to_path_buf(), kind };
    let name = path.file_name().ok_or_else(|| err(WriteErrorKind::NotAFilePath))?;
    // `is_dir` follows a symlink: a link to a directory is refused too rather than replaced.
    if path.is_dir() {
        return Err(err(WriteErrorKind::IsDirectory));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let tmp = dir.join(format!(".{}.tmp-{}-{}", name.to_string_lossy(), std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed)));
    let result = (|| {
        let mut f = fs::OpenOptions::new().write(true).create_new(true).open(&tmp).map_err(|e| err(WriteErrorKind::Create(e)))?;
        f.write_all(bytes).map_err(|e| err(WriteErrorKind::Write(e)))?;
        f.sync_all().map_err(|e| err(WriteErrorKind::Sync(e)))?;
        drop(f);
        fs::rename(&tmp, path).map_err(|e| err(WriteErrorKind::Rename(e)))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
        return result;
    }
    #[cfg(unix)]
    {
        let _ = fs::File::open(&dir).and_then(|d| d.sync_all());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tmnet-fsio-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn limits_kinds_and_missing_files() {
        let d = dir("limits");
        let f = d.join("f.bin");
        fs::write(&f, [7u8; 100]).unwrap();
        assert_eq!(read_bounded(&f, 100).unwrap().len(), 100);
        let e = read_bounded(&f, 99).unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::TooLarge { size: Some(100), limit: 99 }), "{e}");
        assert!(e.kind.is_too_large());
        assert_eq!(e.path, f);
        assert!(matches!(read_bounded(&d, 1 << 20).unwrap_err().kind, ReadErrorKind::NotRegular("a directory")));
        let e = read_bounded(&d.join("nope"), 1 << 20).unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::NotFound));
        assert!(!e.kind.is_too_large());
        fs::write(d.join("empty"), b"").unwrap();
        assert!(read_bounded(&d.join("empty"), 0).unwrap().is_empty());
        fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn devices_through_symlinks_are_refused() {
        let d = dir("dev");
        let z = d.join("z.tmw");
        std::os::unix::fs::symlink("/dev/zero", &z).unwrap();
        let e = read_bounded(&z, 1 << 30).unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::NotRegular("a character device")), "{e}");
        fs::remove_dir_all(&d).unwrap();
    }

    /// The wording both tools print (their integration tests match on parts of it).
    #[test]
    fn read_error_messages() {
        let e = |kind| ReadError { path: PathBuf::from("x/m.tmw"), kind };
        let io = || ReadErrorKind::Io(std::io::Error::new(std::io::ErrorKind::PermissionDenied, "denied"));
        let cases = [
            (e(ReadErrorKind::NotFound), "no such file"),
            (e(ReadErrorKind::NotRegular("a FIFO (named pipe)")), "not a regular file: it is a FIFO (named pipe)"),
            (e(ReadErrorKind::TooLarge { size: Some(5 << 30), limit: 1 << 30 }), "the file is 5368709120 bytes, above the limit of 1073741824 bytes (1 GiB)"),
            (e(ReadErrorKind::TooLarge { size: None, limit: 256 << 20 }), "the file grew past the limit of 268435456 bytes (256 MiB) while it was read"),
        ];
        for (err, reason) in cases {
            assert_eq!(err.kind.to_string(), reason);
            assert_eq!(err.to_string(), format!("cannot read x/m.tmw: {reason}"));
        }
        let err = e(io());
        assert_eq!(err.kind.to_string(), "cannot read: denied");
        assert_eq!(err.to_string(), "cannot read x/m.tmw: denied");
        assert_eq!(human(1000), "1000 bytes");
        assert_eq!(human((1 << 20) + 1), "1048577 bytes");
        assert_eq!(human(4 << 30), "4 GiB");
        assert_eq!(human(16 << 20), "16 MiB");
    }

    #[test]
    fn same_file_resolves_missing_outputs_and_links() {
        let d = dir("same");
        let a = d.join("a.png");
        fs::write(&a, b"x").unwrap();
        assert!(same_file(&a, &d.join(".").join("a.png")));
        assert!(!same_file(&a, &d.join("b.png")));
        #[cfg(unix)]
        {
            let l = d.join("link.png");
            std::os::unix::fs::symlink(&a, &l).unwrap();
            assert!(same_file(&l, &a));
            let h = d.join("hard.png");
            fs::hard_link(&a, &h).unwrap();
            assert!(same_file(&h, &a));
        }
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn first_clash_names_the_write_and_the_read() {
        let d = dir("clash");
        let (a, b) = (d.join("a.png"), d.join("b.png"));
        fs::write(&a, b"a").unwrap();
        fs::write(&b, b"b").unwrap();
        let reads = [a.clone(), b.clone()];
        let fresh = [d.join("o1.obj"), d.join("o2.obj")];
        assert_eq!(first_clash(&fresh, &reads), None);
        assert_eq!(first_clash([d.join("o.obj"), d.join(".").join("b.png")], &reads), Some((1, 1)));
        // A single output against borrowed paths (how `tmnet-weights` calls it).
        assert_eq!(first_clash([a.as_path()], [b.as_path(), a.as_path()]), Some((0, 1)));
        assert_eq!(first_clash(Vec::<PathBuf>::new(), &reads), None);
        fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn atomic_write_replaces_and_leaves_nothing_on_error() {
        let d = dir("atomic");
        let ok = d.join("ok.obj");
        write_atomic(&ok, b"one").unwrap();
        write_atomic(&ok, b"two").unwrap();
        assert_eq!(fs::read(&ok).unwrap(), b"two");
        // The parent "directory" is a regular file: nothing is created, nothing is left.
        let blocker = d.join("blocker");
        fs::write(&blocker, b"x").unwrap();
        let bad = blocker.join("out.obj");
        let e = write_atomic(&bad, b"data").unwrap_err();
        assert!(matches!(e.kind, WriteErrorKind::Create(_)), "{e}");
        assert_eq!(e.path, bad);
        assert!(e.to_string().starts_with(&format!("cannot write {}: cannot create a file in this directory: ", bad.display())), "{e}");
        // A directory at the target is refused and stays.
        let sub = d.join("sub");
        fs::create_dir(&sub).unwrap();
        let e = write_atomic(&sub, b"data").unwrap_err();
        assert!(matches!(e.kind, WriteErrorKind::IsDirectory));
        assert_eq!(e.kind.to_string(), "is a directory");
        assert_eq!(e.to_string(), format!("cannot write {}: it is a directory", sub.display()));
        assert!(sub.is_dir());
        let e = write_atomic(Path::new("/"), b"data").unwrap_err();
        assert!(matches!(e.kind, WriteErrorKind::NotAFilePath));
        assert_eq!(e.to_string(), "cannot write /: not a file path");
        assert_eq!(names(&d), ["blocker", "ok.obj", "sub"], "no temporary file left");
        fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn atomic_write_replaces_a_symlink_instead_of_following_it() {
        let d = dir("link");
        let victim = d.join("victim.txt");
        fs::write(&victim, b"keep me").unwrap();
        let link = d.join("link.obj");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert_eq!(fs::read(&victim).unwrap(), b"keep me");
        assert!(!fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(fs::read(&link).unwrap(), b"new");
        // A symlink to a directory is refused (like the directory), not replaced.
        let sub = d.join("sub");
        fs::create_dir(&sub).unwrap();
        let dlink = d.join("dlink");
        std::os::unix::fs::symlink(&sub, &dlink).unwrap();
        assert!(matches!(write_atomic(&dlink, b"x").unwrap_err().kind, WriteErrorKind::IsDirectory));
        assert!(fs::symlink_metadata(&dlink).unwrap().file_type().is_symlink());
        assert_eq!(names(&d), ["dlink", "link.obj", "sub", "victim.txt"]);
        fs::remove_dir_all(&d).unwrap();
    }
}
