//! The TCU's non-volatile memory in a file (`tcu --nvm FILE`): read at start, written
//! atomically whenever what it keeps changes. File I/O lives here, in the binary's
//! crate; the core only turns its state into an image and back (`dct_tcu::nvm`).
use dct_tcu::nvm::Nvm;
use dct_tcu::Tcu;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A [`Tcu`] whose non-volatile memory lives in a file. As a node it is the TCU;
/// after every input it writes the file if the image changed, so a response that
/// changed it (0x2E, 0x14) goes out only once the file holds the change, and a
/// `kill -9` loses nothing a tester was told.
pub struct PersistedTcu {
    tcu: Tcu,
    path: PathBuf,
    written: Option<u64>,
    /// The last write failed (warned once until one succeeds).
    failing: bool,
}

/// `bytes` to `path` so that the file is the old or the new one, never a mix: a
/// temporary file in the same folder, flushed to disk, renamed over it.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let mut f = fs::File::create(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    fs::rename(&tmp, path)?;
    // The rename itself is durable once the folder is synced.
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::File::open(dir)?.sync_all()
}

impl PersistedTcu {
    /// Reads `path` into `tcu`: a missing file is a first start, an unreadable
    /// content a logged warning, defaults and DTC NvmCorrupt; an I/O error other
    /// than a missing file is an error (the user's to fix: rights, a folder).
    pub fn open(mut tcu: Tcu, path: PathBuf) -> Result<PersistedTcu, String> {
        match fs::read(&path) {
            Ok(bytes) => match Nvm::from_bytes(&bytes) {
                Ok(image) => tcu.restore(Duration::ZERO, &image),
                Err(why) => {
                    tracing::warn!(
                        "non-volatile memory {} unreadable ({why}): starting from defaults",
                        path.display()
                    );
                    tcu.nvm_unreadable(Duration::ZERO, why);
                }
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(format!("cannot read {}: {e}", path.display())),
        }
        let mut p = PersistedTcu {
            tcu,
            path,
            written: None,
            failing: false,
        };
        p.save(Duration::ZERO);
        Ok(p)
    }

    /// Writes the image if it changed, and tells the TCU how that went (the test of
    /// DTC NvmCorrupt; a result that changes the DTC changes the image once more).
    /// The TCU inside, for what the `Node` calls do not carry (diagnostic messages).
    pub(crate) fn tcu_mut(&mut self) -> &mut Tcu {
        &mut self.tcu
    }

    /// Writes the image if it changed since the last write.
    pub(crate) fn save(&mut self, now: dct_core::Timestamp) {
        for _ in 0..2 {
            let g = self.tcu.nvm_generation();
            if self.written == Some(g) {
                return;
            }
            let result = write_atomically(&self.path, &self.tcu.nvm().to_bytes());
            self.written = Some(g);
            match &result {
                Err(e) if !self.failing => tracing::warn!(
                    "cannot write {}: {e} (DTC NvmCorrupt; retried at the next change)",
                    self.path.display()
                ),
                Ok(()) if self.failing => {
                    tracing::info!("{} written again", self.path.display())
                }
                _ => {}
            }
            self.failing = result.is_err();
            self.tcu.nvm_written(now, result.map_err(|e| e.to_string()));
        }
    }
}

impl dct_core::Node for PersistedTcu {
    fn handle_frame(&mut self, now: dct_core::Timestamp, frame: &dct_core::Frame) {
        self.tcu.handle_frame(now, frame);
        self.save(now);
    }
    fn handle_timeout(&mut self, now: dct_core::Timestamp) {
        self.tcu.handle_timeout(now);
        self.save(now);
    }
    fn poll_transmit(&mut self) -> Option<dct_core::Frame> {
        self.tcu.poll_transmit()
    }
    fn poll_timeout(&self) -> Option<dct_core::Timestamp> {
        self.tcu.poll_timeout()
    }
    fn poll_event(&mut self) -> Option<dct_core::Event> {
        self.tcu.poll_event()
    }
}
