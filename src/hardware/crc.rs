//! CRC-32/ISO-HDLC, the checksum of zlib, PNG and Ethernet: polynomial 0x04C11DB7
//! (reflected 0xEDB88320), initial value 0xFFFFFFFF, input and output reflected, final XOR
//! 0xFFFFFFFF. Check value: `crc32(b"123456789") == 0xCBF4_3926`.
//!
//! Table-driven, one byte at a time; the 1 KiB table is built at compile time, so a firmware
//! author can copy the same 20 lines.

/// The byte-wise lookup table of the reflected polynomial.
const TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// The CRC-32/ISO-HDLC of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    c ^ 0xFFFF_FFFF
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn known_vectors() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"a"), 0xE8B7_BE43);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    /// Any single flipped bit changes the checksum.
    #[test]
    fn detects_single_bit_flips() {
        let data = *b"pneumatic-electric hybrid actuator";
        let c = crc32(&data);
        for i in 0..data.len() * 8 {
            let mut d = data;
            d[i / 8] ^= 1 << (i % 8);
            assert_ne!(crc32(&d), c, "bit {i}");
        }
    }
}
