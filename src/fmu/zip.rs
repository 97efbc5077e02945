//! A minimal ZIP writer: the stored method (no compression) with CRC-32, enough for an
//! FMU (a zip of a few files, the largest the shared library). Deterministic: every
//! entry carries the same fixed time stamp (1980-01-01 00:00, the earliest DOS date), so
//! the same inputs give the same archive, byte for byte.
//!
//! Format (APPNOTE.TXT 6.3.x, sections 4.3.7, 4.3.12, 4.3.16): per entry a local file
//! header, the data; then the central directory (one header per entry) and the end of
//! central directory record. No ZIP64: an entry or the archive above 4 GiB is an error.

/// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF),
/// the checksum ZIP stores per entry. Check value: crc32(b"123456789") = 0xCBF43926.
pub fn crc32(data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut c = 0xFFFF_FFFFu32;
    for &b in data {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

/// DOS date of 1980-01-01 (day 1, month 1, year 0 since 1980); time 00:00:00.
const DOS_DATE: u16 = (1 << 5) | 1;
const DOS_TIME: u16 = 0;

/// Archive too large for a ZIP without the ZIP64 extension.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("zip: {0} exceeds 4 GiB (ZIP64 is not written)")]
pub struct TooLarge(pub String);

/// Writes `entries` (path inside the archive with '/' separators, contents) as a
/// stored ZIP archive, in the order given.
pub fn write_stored(entries: &[(&str, &[u8])]) -> Result<Vec<u8>, TooLarge> {
    let u32_of = |n: usize, what: &str| u32::try_from(n).map_err(|_| TooLarge(what.to_string()));
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, data) in entries {
        let offset = u32_of(out.len(), "the archive")?;
        let size = u32_of(data.len(), name)?;
        let crc = crc32(data);
        let name_len = u16::try_from(name.len()).map_err(|_| TooLarge(format!("the name {name}")))?;
        // Version needed 2.0; flags: bit 11 (names are UTF-8); method 0 (stored).
        let common = |v: &mut Vec<u8>| {
            v.extend_from_slice(&20u16.to_le_bytes());
            v.extend_from_slice(&(1u16 << 11).to_le_bytes());
            v.extend_from_slice(&0u16.to_le_bytes());
            v.extend_from_slice(&DOS_TIME.to_le_bytes());
            v.extend_from_slice(&DOS_DATE.to_le_bytes());
            v.extend_from_slice(&crc.to_le_bytes());
            v.extend_from_slice(&size.to_le_bytes()); // compressed size
            v.extend_from_slice(&size.to_le_bytes()); // uncompressed size
            v.extend_from_slice(&name_len.to_le_bytes());
        };
        out.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        common(&mut out);
        out.extend_from_slice(&0u16.to_le_bytes()); // extra field length
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);

        central.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
        central.extend_from_slice(&((3u16 << 8) | 20).to_le_bytes()); // made by: Unix, 2.0
        common(&mut central);
        central.extend_from_slice(&0u16.to_le_bytes()); // extra
        central.extend_from_slice(&0u16.to_le_bytes()); // comment
        central.extend_from_slice(&0u16.to_le_bytes()); // disk number start
        central.extend_from_slice(&0u16.to_le_bytes()); // internal attributes
        central.extend_from_slice(&((0o100644u32) << 16).to_le_bytes()); // external: -rw-r--r--
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let cd_offset = u32_of(out.len(), "the archive")?;
    let cd_size = u32_of(central.len(), "the central directory")?;
    let n = u16::try_from(entries.len()).map_err(|_| TooLarge("the number of entries".into()))?;
    out.extend_from_slice(&central);
    out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes()); // this disk
    out.extend_from_slice(&0u16.to_le_bytes()); // disk with the central directory
    out.extend_from_slice(&n.to_le_bytes());
    out.extend_from_slice(&n.to_le_bytes());
    out.extend_from_slice(&cd_size.to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes()); // comment length
    let _ = u32_of(out.len(), "the archive")?;
    Ok(out)
}

/// Reads back a stored archive written by [`write_stored`]: (name, contents) per entry
/// from the central directory, each checked against its CRC-32. For tests and for
/// `stickslip fmu` to check what it wrote; `None` on any inconsistency.
pub fn read_stored(zip: &[u8]) -> Option<Vec<(String, Vec<u8>)>> {
    let u16_at = |i: usize| Some(u16::from_le_bytes(zip.get(i..i + 2)?.try_into().ok()?));
    let u32_at = |i: usize| Some(u32::from_le_bytes(zip.get(i..i + 4)?.try_into().ok()?));
    let eocd = zip.len().checked_sub(22)?;
    if u32_at(eocd)? != 0x0605_4b50 {
        return None;
    }
    let n = u16_at(eocd + 10)? as usize;
    let mut p = u32_at(eocd + 16)? as usize;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        if u32_at(p)? != 0x0201_4b50 || u16_at(p + 10)? != 0 {
            return None;
        }
        let crc = u32_at(p + 16)?;
        let size = u32_at(p + 20)? as usize;
        let name_len = u16_at(p + 28)? as usize;
        let extra = u16_at(p + 30)? as usize + u16_at(p + 32)? as usize;
        let local = u32_at(p + 42)? as usize;
        let name = String::from_utf8(zip.get(p + 46..p + 46 + name_len)?.to_vec()).ok()?;
        if u32_at(local)? != 0x0403_4b50 {
            return None;
        }
        let start = local + 30 + u16_at(local + 26)? as usize + u16_at(local + 28)? as usize;
        let data = zip.get(start..start + size)?.to_vec();
        if crc32(&data) != crc {
            return None;
        }
        out.push((name, data));
        p += 46 + name_len + extra;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_check_value() {
        // The standard check value of CRC-32/ISO-HDLC, and the empty input.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
    }

    #[test]
    fn round_trip_and_layout() {
        let big: Vec<u8> = (0..70_000u32).map(|i| (i * 7 % 251) as u8).collect();
        let z = write_stored(&[("a.txt", b"hello"), ("dir/b.bin", &big), ("empty", b"")]).unwrap();
        // Local header + name + data per entry, 46 + name per central entry, 22 of end record.
        let names = 5 + 9 + 5;
        assert_eq!(z.len(), 3 * 30 + names + 5 + big.len() + 3 * 46 + names + 22);
        let back = read_stored(&z).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!((back[0].0.as_str(), back[0].1.as_slice()), ("a.txt", &b"hello"[..]));
        assert_eq!(back[1].1, big);
        assert!(back[2].1.is_empty());
        // A flipped data byte fails its CRC.
        let mut bad = z.clone();
        bad[30 + 5] ^= 1;
        assert!(read_stored(&bad).is_none());
        // Deterministic.
        assert_eq!(z, write_stored(&[("a.txt", b"hello"), ("dir/b.bin", &big), ("empty", b"")]).unwrap());
    }
}
