//! A small, bounds-checked reader for the zip archives `torch.save` writes (PyTorch >= 1.6).
//!
//! torch writes every entry STORED (uncompressed, data 64-byte aligned through padding in the local
//! header's extra field) and always adds zip64 end records. This reader follows the central
//! directory (zip64 when present), checks every offset and size against the file, and verifies
//! CRC-32 of the entries it returns. Compressed or encrypted entries are reported as unsupported.
#![forbid(unsafe_code)]

use crate::error::{ibail, Result};

/// One archive member.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZipEntry {
    /// Member name ("archive/data.pkl").
    pub name: String,
    /// Absolute offset of its data in the file.
    pub offset: usize,
    /// Length of its data.
    pub len: usize,
    /// CRC-32 from the central directory.
    pub crc32: u32,
    /// Compression method (0 = stored).
    pub method: u16,
}

/// A parsed archive borrowing the file.
#[derive(Debug)]
pub struct ZipArchive<'a> {
    file: &'a [u8],
    /// Every member in central-directory order.
    pub entries: Vec<ZipEntry>,
}

const EOCD_SIG: u32 = 0x0605_4b50;
const ZIP64_LOCATOR_SIG: u32 = 0x0706_4b50;
const ZIP64_EOCD_SIG: u32 = 0x0606_4b50;
const CDH_SIG: u32 = 0x0201_4b50;
const LFH_SIG: u32 = 0x0403_4b50;
/// Most members accepted.
pub const MAX_ENTRIES: usize = 1 << 20;

fn rd(file: &[u8], at: usize, n: usize, what: &str) -> Result<u64> {
    match at.checked_add(n) {
        Some(end) if end <= file.len() => {
            let mut v = 0u64;
            for (i, &b) in file[at..end].iter().enumerate() {
                v |= (b as u64) << (8 * i);
            }
            Ok(v)
        }
        _ => ibail!(Truncated, "zip {} at offset {} lies beyond the end of the file ({} bytes)", what, at, file.len()),
    }
}

impl<'a> ZipArchive<'a> {
    /// Parse the central directory of `file`.
    pub fn parse(file: &'a [u8]) -> Result<Self> {
        if file.len() < 22 {
            ibail!(Truncated, "zip file of {} bytes is shorter than an end-of-central-directory record", file.len());
        }
        // The EOCD is the last 22 bytes plus a comment of at most 65535 bytes.
        let lowest = file.len().saturating_sub(22 + 0xffff);
        let sig = EOCD_SIG.to_le_bytes();
        let mut eocd = None;
        let mut end = file.len() - 18; // exclusive end of the window holding candidate signatures
        while let Some(i) = file[lowest..end].windows(4).rposition(|w| w == sig) {
            let at = lowest + i;
            let comment = rd(file, at + 20, 2, "comment length")? as usize;
            if at + 22 + comment == file.len() {
                eocd = Some(at);
                break;
            }
            end = at + 3;
        }
        let Some(eocd) = eocd else {
            ibail!(Truncated, "zip end-of-central-directory record not found (file truncated or not a zip)")
        };
        let mut count = rd(file, eocd + 10, 2, "entry count")?;
        let mut cd_size = rd(file, eocd + 12, 4, "central directory size")?;
        let mut cd_off = rd(file, eocd + 16, 4, "central directory offset")?;
        if eocd >= 20 && rd(file, eocd - 20, 4, "zip64 locator")? as u32 == ZIP64_LOCATOR_SIG {
            let z = rd(file, eocd - 12, 8, "zip64 end record offset")?;
            let z = usize::try_from(z).unwrap_or(usize::MAX);
            if rd(file, z, 4, "zip64 end record")? as u32 != ZIP64_EOCD_SIG {
                ibail!(Format, "zip64 end record expected at offset {}", z);
            }
            count = rd(file, z + 32, 8, "zip64 entry count")?;
            cd_size = rd(file, z + 40, 8, "zip64 central directory size")?;
            cd_off = rd(file, z + 48, 8, "zip64 central directory offset")?;
        }
        let cd_end = cd_off.checked_add(cd_size).filter(|&e| e <= file.len() as u64);
        let Some(cd_end) = cd_end else {
            ibail!(Truncated, "zip central directory [{}, +{}) lies beyond the end of the file ({} bytes)", cd_off, cd_size, file.len())
        };
        if count as usize > MAX_ENTRIES || count.saturating_mul(46) > cd_size {
            ibail!(Format, "zip declares {} entries, which cannot fit in a {}-byte central directory", count, cd_size);
        }
        let mut entries = Vec::with_capacity(count as usize);
        let mut p = cd_off as usize;
        for i in 0..count {
            if p + 46 > cd_end as usize || rd(file, p, 4, "central directory header")? as u32 != CDH_SIG {
                ibail!(Format, "zip central directory entry {} at offset {} is malformed", i, p);
            }
            let flags = rd(file, p + 8, 2, "flags")? as u16;
            let method = rd(file, p + 10, 2, "method")? as u16;
            let crc32 = rd(file, p + 16, 4, "crc")? as u32;
            let mut csize = rd(file, p + 20, 4, "compressed size")?;
            let mut usize_ = rd(file, p + 24, 4, "size")?;
            let nlen = rd(file, p + 28, 2, "name length")? as usize;
            let elen = rd(file, p + 30, 2, "extra length")? as usize;
            let clen = rd(file, p + 32, 2, "comment length")? as usize;
            let mut lho = rd(file, p + 42, 4, "local header offset")?;
            let name_at = p + 46;
            if name_at + nlen + elen + clen > cd_end as usize {
                ibail!(Format, "zip central directory entry {} at offset {} overruns the directory", i, p);
            }
            let name = std::str::from_utf8(&file[name_at..name_at + nlen])
                .map_err(|_| crate::error::ierr!(Format, "zip entry {} name at offset {} is not UTF-8", i, name_at))?
                .to_owned();
            // zip64 extended information.
            let mut x = name_at + nlen;
            let xend = x + elen;
            while x + 4 <= xend {
                let id = rd(file, x, 2, "extra id")?;
                let sz = rd(file, x + 2, 2, "extra size")? as usize;
                let body = x + 4;
                if body + sz > xend {
                    ibail!(Format, "zip entry '{}': extra field at offset {} overruns", name, x);
                }
                if id == 1 {
                    let mut q = body;
                    let mut next = |v: &mut u64| -> Result<()> {
                        if *v == 0xffff_ffff {
                            if q + 8 > body + sz {
                                ibail!(Format, "zip entry '{}': zip64 extra field too short", name);
                            }
                            *v = rd(file, q, 8, "zip64 field")?;
                            q += 8;
                        }
                        Ok(())
                    };
                    next(&mut usize_)?;
                    next(&mut csize)?;
                    next(&mut lho)?;
                }
                x = body + sz;
            }
            if flags & 1 != 0 {
                ibail!(Unsupported, "zip entry '{}' is encrypted", name);
            }
            let lho = usize::try_from(lho).unwrap_or(usize::MAX);
            if rd(file, lho, 4, "local header")? as u32 != LFH_SIG {
                ibail!(Format, "zip entry '{}': no local header at offset {}", name, lho);
            }
            let lnlen = rd(file, lho + 26, 2, "local name length")? as usize;
            let lelen = rd(file, lho + 28, 2, "local extra length")? as usize;
            let data = lho + 30 + lnlen + lelen;
            match (data as u64).checked_add(csize) {
                Some(end) if end <= file.len() as u64 => {}
                _ => ibail!(Truncated, "zip entry '{}': {} bytes at offset {} lie beyond the end of the file ({} bytes)", name, csize, data, file.len()),
            }
            if method == 0 && csize != usize_ {
                ibail!(Format, "zip entry '{}' is stored but its sizes differ ({} vs {})", name, csize, usize_);
            }
            entries.push(ZipEntry { name, offset: data, len: csize as usize, crc32, method });
            p = name_at + nlen + elen + clen;
        }
        Ok(ZipArchive { file, entries })
    }

    /// The member called `name`.
    pub fn entry(&self, name: &str) -> Option<&ZipEntry> {
        self.entries.iter().find(|e| e.name == name)
    }

    /// The stored bytes of `e`, CRC-checked.
    pub fn data(&self, e: &ZipEntry) -> Result<&'a [u8]> {
        if e.method != 0 {
            ibail!(
                Unsupported,
                "zip entry '{}' is compressed (method {}); torch.save writes stored entries — re-save the file with torch.save",
                e.name,
                e.method
            );
        }
        let d = &self.file[e.offset..e.offset + e.len];
        let c = crc32(d);
        if c != e.crc32 {
            ibail!(Format, "zip entry '{}' at offset {} fails its CRC-32 check (stored {:08x}, computed {:08x})", e.name, e.offset, e.crc32, c);
        }
        Ok(d)
    }
}

/// CRC-32 (IEEE 802.3, reflected, as zip uses).
pub fn crc32(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[[u32; 256]; 8]> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let mut t = [[0u32; 256]; 8];
        for i in 0..256u32 {
            let mut c = i;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            }
            t[0][i as usize] = c;
        }
        for i in 0..256 {
            for k in 1..8 {
                let prev = t[k - 1][i];
                t[k][i] = (prev >> 8) ^ t[0][(prev & 0xff) as usize];
            }
        }
        t
    });
    let mut c = !0u32;
    let mut chunks = data.chunks_exact(8);
    for b in &mut chunks {
        let lo = c ^ u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        c = t[7][(lo & 0xff) as usize]
            ^ t[6][((lo >> 8) & 0xff) as usize]
            ^ t[5][((lo >> 16) & 0xff) as usize]
            ^ t[4][(lo >> 24) as usize]
            ^ t[3][b[4] as usize]
            ^ t[2][b[5] as usize]
            ^ t[1][b[6] as usize]
            ^ t[0][b[7] as usize];
    }
    for &b in chunks.remainder() {
        c = (c >> 8) ^ t[0][((c ^ b as u32) & 0xff) as usize];
    }
    !c
}

/// Test helper: a STORED zip with zip64 end records, laid out the way torch writes it (data
/// 64-byte aligned through local extra-field padding).
#[doc(hidden)]
pub fn write_stored(members: &[(&str, &[u8])]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, data) in members {
        let lho = out.len();
        let base = lho + 30 + name.len() + 4;
        let pad = (64 - base % 64) % 64;
        let elen = 4 + pad;
        out.extend_from_slice(&LFH_SIG.to_le_bytes());
        out.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 0, 0, 0]); // version, flags, method, time, date
        out.extend_from_slice(&crc32(data).to_le_bytes());
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(&(name.len() as u16).to_le_bytes());
        out.extend_from_slice(&(elen as u16).to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(&0x4246u16.to_le_bytes()); // "FB" padding field, as torch writes
        out.extend_from_slice(&(pad as u16).to_le_bytes());
        out.resize(out.len() + pad, b'Z');
        out.extend_from_slice(data);
        central.extend_from_slice(&CDH_SIG.to_le_bytes());
        central.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        central.extend_from_slice(&crc32(data).to_le_bytes());
        central.extend_from_slice(&(data.len() as u32).to_le_bytes());
        central.extend_from_slice(&(data.len() as u32).to_le_bytes());
        central.extend_from_slice(&(name.len() as u16).to_le_bytes());
        central.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]); // extra, comment, disk, attrs
        central.extend_from_slice(&(lho as u32).to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let cd_off = out.len();
    out.extend_from_slice(&central);
    let z64 = out.len();
    out.extend_from_slice(&ZIP64_EOCD_SIG.to_le_bytes());
    out.extend_from_slice(&44u64.to_le_bytes());
    out.extend_from_slice(&[0x1e, 3, 0x2d, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    out.extend_from_slice(&(members.len() as u64).to_le_bytes());
    out.extend_from_slice(&(members.len() as u64).to_le_bytes());
    out.extend_from_slice(&(central.len() as u64).to_le_bytes());
    out.extend_from_slice(&(cd_off as u64).to_le_bytes());
    out.extend_from_slice(&ZIP64_LOCATOR_SIG.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&(z64 as u64).to_le_bytes());
    out.extend_from_slice(&1u32.to_le_bytes());
    out.extend_from_slice(&EOCD_SIG.to_le_bytes());
    out.extend_from_slice(&[0, 0, 0, 0]);
    out.extend_from_slice(&(members.len() as u16).to_le_bytes());
    out.extend_from_slice(&(members.len() as u16).to_le_bytes());
    out.extend_from_slice(&(central.len() as u32).to_le_bytes());
    out.extend_from_slice(&(cd_off as u32).to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_known_value() {
        assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
        assert_eq!(crc32(b""), 0);
        let long: Vec<u8> = (0..1000u32).map(|i| (i * 7) as u8).collect();
        // bytewise reference
        let mut c = !0u32;
        for &b in &long {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        assert_eq!(crc32(&long), !c);
    }

    #[test]
    fn round_trip_and_truncation() {
        let z = write_stored(&[("a/data.pkl", b"hello"), ("a/data/0", &[1, 2, 3, 4])]);
        let a = ZipArchive::parse(&z).unwrap();
        assert_eq!(a.entries.len(), 2);
        assert_eq!(a.data(a.entry("a/data.pkl").unwrap()).unwrap(), b"hello");
        assert_eq!(a.entry("a/data/0").unwrap().offset % 64, 0);
        for cut in 0..z.len() {
            if let Ok(a) = ZipArchive::parse(&z[..cut]) {
                a.entries.iter().for_each(|e| drop(a.data(e)));
            }
        }
        let mut bad = z.clone();
        let off = a.entry("a/data.pkl").unwrap().offset;
        bad[off] ^= 1;
        let a = ZipArchive::parse(&bad).unwrap();
        let e = a.data(a.entry("a/data.pkl").unwrap()).unwrap_err();
        assert!(e.message().contains("CRC"), "{e}");
    }
}
