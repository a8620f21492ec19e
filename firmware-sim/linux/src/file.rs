//! File-backed flash for the Linux firmware program: one file per region in a flash directory
//! (`slot-a.bin`, `slot-b.bin`, `meta-a.bin`, `meta-b.bin`), each created full-size and erased
//! (`0xFF`) when missing. Every erase and write is flushed to the disk (`sync_data`) before it
//! returns, so a killed process leaves what a power cut would.

extern crate std;

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::vec;

use asvm_firmware::can::msg::flash::Slot;
use asvm_firmware::flash::storage::{FlashStorage, Region, StorageError, ERASED};

/// Flash regions in files.
#[derive(Debug)]
pub struct FileFlash {
    files: [File; 4],
    slot_len: usize,
    page: usize,
}

impl FileFlash {
    /// Opens (or creates) the flash directory `dir` with image regions of `slot_len` bytes
    /// (rounded down to whole pages) and one `page`-byte metadata page per slot (`page` ≥ 64).
    /// A file of the wrong size is an error (`InvalidData`) rather than silently reshaped.
    pub fn open(dir: &Path, slot_len: usize, page: usize) -> std::io::Result<Self> {
        if page < 64 {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "page size below 64 bytes"));
        }
        let slot_len = slot_len - slot_len % page;
        std::fs::create_dir_all(dir)?;
        let open = |name: &str, len: usize| -> std::io::Result<File> {
            let path = dir.join(name);
            let mut f = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path)?;
            let have = f.metadata()?.len();
            if have == 0 {
                f.write_all(&vec![ERASED; len])?;
                f.sync_all()?;
            } else if have != len as u64 {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    std::format!("{}: {have} bytes, expected {len}", path.display()),
                ));
            }
            Ok(f)
        };
        Ok(FileFlash {
            files: [
                open("slot-a.bin", slot_len)?,
                open("slot-b.bin", slot_len)?,
                open("meta-a.bin", page)?,
                open("meta-b.bin", page)?,
            ],
            slot_len,
            page,
        })
    }

    fn file(&mut self, region: Region) -> &mut File {
        let i = match region {
            Region::Image(Slot::A) => 0,
            Region::Image(Slot::B) => 1,
            Region::Meta(Slot::A) => 2,
            Region::Meta(Slot::B) => 3,
        };
        &mut self.files[i]
    }

    fn check(&self, region: Region, offset: usize, len: usize) -> Result<(), StorageError> {
        match offset.checked_add(len) {
            Some(end) if end <= self.region_len(region) => Ok(()),
            _ => Err(StorageError::OutOfRange),
        }
    }

    fn put(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError> {
        let f = self.file(region);
        f.seek(SeekFrom::Start(offset as u64)).map_err(|_| StorageError::Device)?;
        f.write_all(data).map_err(|_| StorageError::Device)?;
        f.sync_data().map_err(|_| StorageError::Device)
    }
}

impl FlashStorage for FileFlash {
    fn page_size(&self) -> usize {
        self.page
    }

    fn region_len(&self, region: Region) -> usize {
        match region {
            Region::Image(_) => self.slot_len,
            Region::Meta(_) => self.page,
        }
    }

    fn erase_page(&mut self, region: Region, page: usize) -> Result<(), StorageError> {
        let offset = page.checked_mul(self.page).ok_or(StorageError::OutOfRange)?;
        self.check(region, offset, self.page)?;
        let blank = vec![ERASED; self.page];
        self.put(region, offset, &blank)
    }

    fn write(&mut self, region: Region, offset: usize, data: &[u8]) -> Result<(), StorageError> {
        self.check(region, offset, data.len())?;
        self.put(region, offset, data)
    }

    fn read(&mut self, region: Region, offset: usize, buf: &mut [u8]) -> Result<(), StorageError> {
        self.check(region, offset, buf.len())?;
        let f = self.file(region);
        f.seek(SeekFrom::Start(offset as u64)).map_err(|_| StorageError::Device)?;
        f.read_exact(buf).map_err(|_| StorageError::Device)
    }
}
