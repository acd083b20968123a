//! Checks an MCAP record's length fields before the `mcap` crate parses it. That parser reserves
//! whatever a string's or a chunk's length field says before it reads the bytes (fuzzing found a
//! corrupt header asking for 4 GB: `BENCHMARKS.md`, "Fuzzing"), so every length that leads to
//! an allocation must first be shown to fit in its record. Field layouts: the MCAP
//! specification's record table (`docs/recording.md` links it). Reads, never allocates.

/// Opcodes of the records that carry lengths (MCAP specification).
pub mod opcode {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const DATA_END: u8 = 0x0F;
}

/// A length field that claims more bytes than its record has left.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("record {opcode:#04x}'s {field} claims {claimed} bytes, {available} are left in the record")]
pub struct LengthError {
    pub opcode: u8,
    pub field: &'static str,
    pub claimed: u64,
    pub available: usize,
}

/// Walks one record's fields.
struct Fields<'a> {
    opcode: u8,
    body: &'a [u8],
    at: usize,
}

impl Fields<'_> {
    fn left(&self) -> usize {
        self.body.len().saturating_sub(self.at)
    }

    fn too_long(&self, field: &'static str, claimed: u64) -> LengthError {
        LengthError { opcode: self.opcode, field, claimed, available: self.left() }
    }

    /// Skips `n` fixed bytes (a record too short for them is the parser's to report).
    fn fixed(&mut self, n: usize) -> Result<(), LengthError> {
        if n > self.left() {
            return Err(self.too_long("fixed fields", n as u64));
        }
        self.at += n;
        Ok(())
    }

    fn length<const N: usize>(&mut self, field: &'static str) -> Result<u64, LengthError> {
        let bytes: [u8; N] = self
            .body
            .get(self.at..self.at + N)
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| self.too_long(field, N as u64))?;
        self.at += N;
        let mut wide = [0u8; 8];
        wide[..N].copy_from_slice(&bytes);
        Ok(u64::from_le_bytes(wide))
    }

    /// A u32 (or u64 when `N` = 8) byte count followed by that many bytes.
    fn prefixed<const N: usize>(&mut self, field: &'static str) -> Result<(), LengthError> {
        let claimed = self.length::<N>(field)?;
        if claimed > self.left() as u64 {
            return Err(self.too_long(field, claimed));
        }
        self.at += claimed as usize;
        Ok(())
    }

    fn string(&mut self, field: &'static str) -> Result<(), LengthError> {
        self.prefixed::<4>(field)
    }

    /// A map of strings to strings: a u32 byte count, then key and value strings within it.
    fn string_map(&mut self, field: &'static str) -> Result<(), LengthError> {
        let claimed = self.length::<4>(field)?;
        if claimed > self.left() as u64 {
            return Err(self.too_long(field, claimed));
        }
        let end = self.at + claimed as usize;
        let mut inner = Fields { opcode: self.opcode, body: &self.body[..end], at: self.at };
        while inner.at < end {
            inner.string(field)?;
            inner.string(field)?;
        }
        self.at = end;
        Ok(())
    }
}

/// Checks the length fields of one record's body (the bytes after its opcode and length).
/// Unknown opcodes and records without variable-length fields pass.
pub fn check_lengths(opcode: u8, body: &[u8]) -> Result<(), LengthError> {
    use opcode::*;
    let mut f = Fields { opcode, body, at: 0 };
    match opcode {
        HEADER => {
            f.string("profile")?;
            f.string("library")
        }
        SCHEMA => {
            f.fixed(2)?;
            f.string("name")?;
            f.string("encoding")?;
            f.prefixed::<4>("data")
        }
        CHANNEL => {
            f.fixed(4)?;
            f.string("topic")?;
            f.string("message encoding")?;
            f.string_map("metadata")
        }
        CHUNK => {
            f.fixed(28)?;
            f.string("compression")?;
            f.prefixed::<8>("records")
        }
        MESSAGE_INDEX => {
            f.fixed(2)?;
            f.prefixed::<4>("records")
        }
        CHUNK_INDEX => {
            f.fixed(32)?;
            f.prefixed::<4>("message index offsets")?;
            f.fixed(8)?;
            f.string("compression")
        }
        ATTACHMENT => {
            f.fixed(16)?;
            f.string("name")?;
            f.string("media type")?;
            f.prefixed::<8>("data")
        }
        ATTACHMENT_INDEX => {
            f.fixed(40)?;
            f.string("name")?;
            f.string("media type")
        }
        STATISTICS => {
            // message count u64, schema count u16, four u32 counts, start and end time u64.
            f.fixed(42)?;
            f.prefixed::<4>("channel message counts")
        }
        METADATA => {
            f.string("name")?;
            f.string_map("metadata")
        }
        METADATA_INDEX => {
            f.fixed(16)?;
            f.string("name")
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    #[test]
    fn well_formed_records_pass() {
        let header = [string("avi-ht"), string("us")].concat();
        assert_eq!(check_lengths(opcode::HEADER, &header), Ok(()));
        let mut map = Vec::new();
        let entries = [string("k"), string("value")].concat();
        map.extend((entries.len() as u32).to_le_bytes());
        map.extend(entries);
        let channel = [vec![1, 0, 2, 0], string("/camera/0"), string("raw"), map].concat();
        assert_eq!(check_lengths(opcode::CHANNEL, &channel), Ok(()));
        let mut chunk = vec![0u8; 28];
        chunk.extend(string("zstd"));
        chunk.extend(3u64.to_le_bytes());
        chunk.extend([1, 2, 3]);
        assert_eq!(check_lengths(opcode::CHUNK, &chunk), Ok(()));
        assert_eq!(check_lengths(0x80, &[0xFF; 3]), Ok(()), "a private record passes");
    }

    /// The fuzzing find: a header whose string claims 4 GB is refused before any allocation.
    #[test]
    fn a_length_beyond_its_record_is_refused_by_field() {
        let mut header = u32::MAX.to_le_bytes().to_vec();
        header.extend(b"avi");
        let e = check_lengths(opcode::HEADER, &header).unwrap_err();
        assert_eq!((e.field, e.claimed, e.available), ("profile", u32::MAX as u64, 3));
        assert!(e.to_string().contains("record 0x01's profile claims 4294967295 bytes"), "{e}");

        // A metadata map whose inner value overruns the map.
        let mut inner = string("key");
        inner.extend(1000u32.to_le_bytes());
        let mut metadata = string("session");
        metadata.extend((inner.len() as u32).to_le_bytes());
        metadata.extend(inner);
        assert_eq!(check_lengths(opcode::METADATA, &metadata).unwrap_err().field, "metadata");

        // A schema whose data length overruns.
        let schema = [vec![1, 0], string("n"), string("e"), 99u32.to_le_bytes().to_vec()].concat();
        assert_eq!(check_lengths(opcode::SCHEMA, &schema).unwrap_err().field, "data");
    }
}
