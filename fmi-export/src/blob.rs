//! Serialized FMU states: a pointer-free, versioned, checksummed byte format.
//!
//! ```text
//! magic "FMI2STv\0" | format version u32 | GUID length u32 | GUID | payload length u64 |
//! payload (postcard) | CRC-32 of everything before it
//! ```
//! Little-endian. A blob from another FMU, another version or with a flipped bit is refused
//! with a message saying which check failed.

use crate::instance::{Fail, Res};
use serde::de::DeserializeOwned;
use serde::Serialize;

const MAGIC: &[u8; 8] = b"FMI2STv\0";
pub const FORMAT_VERSION: u32 = 1;

pub fn encode<T: Serialize>(guid: &str, value: &T) -> Res<Vec<u8>> {
    let payload = postcard::to_stdvec(value)
        .map_err(|e| Fail::refuse(format!("cannot serialize FMU state: {e}")))?;
    let mut out = Vec::with_capacity(payload.len() + guid.len() + 32);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(guid.len() as u32).to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

struct Reader<'a> {
    rest: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Res<&'a [u8]> {
        if self.rest.len() < n {
            return Err(Fail::refuse(format!(
                "serialized FMU state truncated in {what}"
            )));
        }
        let (a, b) = self.rest.split_at(n);
        self.rest = b;
        Ok(a)
    }

    fn u32(&mut self, what: &str) -> Res<u32> {
        let b = self.take(4, what)?;
        let a: [u8; 4] = b
            .try_into()
            .map_err(|_| Fail::refuse(format!("serialized FMU state truncated in {what}")))?;
        Ok(u32::from_le_bytes(a))
    }

    fn u64(&mut self, what: &str) -> Res<u64> {
        let lo = u64::from(self.u32(what)?);
        let hi = u64::from(self.u32(what)?);
        Ok(lo | (hi << 32))
    }
}

pub fn decode<T: DeserializeOwned>(guid: &str, bytes: &[u8]) -> Res<T> {
    if bytes.len() < MAGIC.len() + 4 {
        return Err(Fail::refuse(format!(
            "serialized FMU state of {} bytes is too short",
            bytes.len()
        )));
    }
    let mut r = Reader { rest: bytes };
    if r.take(MAGIC.len(), "magic")? != MAGIC {
        return Err(Fail::refuse(
            "not a serialized FMU state of this FMU family (bad magic)",
        ));
    }
    let version = r.u32("version")?;
    if version != FORMAT_VERSION {
        return Err(Fail::refuse(format!(
            "serialized FMU state format {version}, this FMU reads {FORMAT_VERSION}"
        )));
    }
    let glen = r.u32("GUID length")? as usize;
    let g = r.take(glen, "GUID")?;
    if g != guid.as_bytes() {
        return Err(Fail::refuse(format!(
            "serialized FMU state belongs to FMU {}, not this one ({guid})",
            String::from_utf8_lossy(g)
        )));
    }
    let plen = r.u64("payload length")?;
    let plen = usize::try_from(plen).map_err(|_| Fail::refuse("payload length out of range"))?;
    let payload = r.take(plen, "payload")?;
    let body_len = bytes.len() - r.rest.len();
    let crc = r.u32("checksum")?;
    if !r.rest.is_empty() {
        return Err(Fail::refuse(format!(
            "{} unexpected bytes after the serialized FMU state",
            r.rest.len()
        )));
    }
    if crc32fast::hash(bytes.get(..body_len).unwrap_or_default()) != crc {
        return Err(Fail::refuse(
            "serialized FMU state is corrupt (checksum mismatch)",
        ));
    }
    postcard::from_bytes(payload)
        .map_err(|e| Fail::refuse(format!("serialized FMU state payload unreadable: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_every_corruption_refused() {
        let v: (f64, Vec<u32>) = (1.5, vec![1, 2, 3]);
        let b = encode("{g}", &v).unwrap();
        assert_eq!(decode::<(f64, Vec<u32>)>("{g}", &b).unwrap(), v);
        assert!(decode::<(f64, Vec<u32>)>("{other}", &b)
            .unwrap_err()
            .msg
            .contains("belongs to FMU"));
        for cut in 0..b.len() {
            assert!(
                decode::<(f64, Vec<u32>)>("{g}", &b[..cut]).is_err(),
                "truncated at {cut}"
            );
        }
        for i in 0..b.len() {
            for bit in 0..8 {
                let mut c = b.clone();
                c[i] ^= 1 << bit;
                assert!(
                    decode::<(f64, Vec<u32>)>("{g}", &c).is_err(),
                    "bit {bit} of byte {i}"
                );
            }
        }
        let mut longer = b.clone();
        longer.push(0);
        assert!(decode::<(f64, Vec<u32>)>("{g}", &longer).is_err());
    }

    const GUID: &str = "{g}";

    proptest::proptest! {
        #[test]
        fn decode_never_panics_on_arbitrary_bytes(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..256)) {
            let _ = decode::<(f64, Vec<u32>)>("{g}", &bytes);
        }

        #[test]
        fn decode_refuses_every_edit_of_a_valid_blob(pos in 0usize..64, byte in proptest::prelude::any::<u8>(), cut in 0usize..64) {
            let b = encode(GUID, &(2.5f64, vec![7u32; 5])).unwrap();
            let mut c = b.clone();
            let p = pos % c.len();
            proptest::prop_assume!(c[p] != byte);
            c[p] = byte;
            let edited = decode::<(f64, Vec<u32>)>(GUID, &c).is_err();
            proptest::prop_assert!(edited);
            let cut = cut % b.len();
            let truncated = decode::<(f64, Vec<u32>)>(GUID, &b[..cut]).is_err();
            proptest::prop_assert!(truncated);
        }
    }
}
