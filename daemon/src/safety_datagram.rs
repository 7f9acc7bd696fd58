//! The FDS1 safety datagram (`../shared/spec/safety-channel.md`): pure encoding, decoding
//! and authentication, and the key file both ends read. No sockets, no clocks, no state —
//! the replay high-water mark lives in the listener, which passes it in.
//!
//! Layout (56 bytes, little-endian):
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 4 | magic `FDS1` |
//! | 4 | 1 | command: 1 FULL_STOP, 2 RESUME, 3 PING; bit 7 set in an acknowledgement |
//! | 5 | 3 | zero |
//! | 8 | 8 | counter (u64), strictly increasing per key |
//! | 16 | 8 | sender time, Unix ms (u64), informational |
//! | 24 | 32 | HMAC-SHA256 over bytes 0..24 with the shared key |
//!
//! Checks, cheapest first so a flood of junk costs no HMAC: length, magic, command byte,
//! reserved bytes, then the tag (constant time, `hmac`'s `verify_slice`), then — for
//! commands, by the caller's high-water mark — the counter.

use hmac::{KeyInit, Mac};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

type HmacSha256 = hmac::Hmac<sha2::Sha256>;

/// Length of every datagram, commands and acknowledgements alike.
pub const DATAGRAM_LEN: usize = 56;
/// The first four bytes.
pub const MAGIC: [u8; 4] = *b"FDS1";
/// Bytes covered by the tag.
const SIGNED_LEN: usize = 24;
/// Bit 7 of the command byte marks an acknowledgement.
const ACK_BIT: u8 = 0x80;

/// What a datagram asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Command {
    /// Bring the vehicle to rest along the path and hold (latched until RESUME).
    FullStop = 1,
    /// Release a latched full stop.
    Resume = 2,
    /// Liveness probe (feeds the optional dead-man).
    Ping = 3,
}

impl Command {
    /// Every command, in wire order.
    #[cfg(test)]
    pub const ALL: [Command; 3] = [Command::FullStop, Command::Resume, Command::Ping];

    /// The command byte of a request.
    pub fn byte(self) -> u8 {
        self as u8
    }

    /// The command of a request byte (bit 7 clear).
    pub fn from_byte(b: u8) -> Option<Command> {
        match b {
            1 => Some(Command::FullStop),
            2 => Some(Command::Resume),
            3 => Some(Command::Ping),
            _ => None,
        }
    }

    /// Upper-case wire name (`FULL_STOP`, `RESUME`, `PING`).
    pub fn name(self) -> &'static str {
        match self {
            Command::FullStop => "FULL_STOP",
            Command::Resume => "RESUME",
            Command::Ping => "PING",
        }
    }
}

/// Whether a datagram is a request to the vehicle or the vehicle's acknowledgement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Sender → vehicle (command byte 1, 2, 3).
    Request,
    /// Vehicle → sender (command byte 0x81, 0x82, 0x83).
    Ack,
}

/// A datagram's fields (the tag is computed on encoding and checked on decoding).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Datagram {
    /// What it asks for (or acknowledges).
    pub command: Command,
    /// Request or acknowledgement.
    pub direction: Direction,
    /// The counter: strictly increasing per key for requests, the request's own in an ack.
    pub counter: u64,
    /// Sender's clock, Unix milliseconds (informational; never checked).
    pub time_unix_ms: u64,
}

impl Datagram {
    /// A request.
    pub fn request(command: Command, counter: u64, time_unix_ms: u64) -> Self {
        Datagram {
            command,
            direction: Direction::Request,
            counter,
            time_unix_ms,
        }
    }

    /// The acknowledgement of this request: same command with bit 7 set, same counter, the
    /// acknowledger's time.
    pub fn ack(&self, time_unix_ms: u64) -> Self {
        Datagram {
            direction: Direction::Ack,
            time_unix_ms,
            ..*self
        }
    }

    /// The 56 bytes, tagged with `key`.
    pub fn encode(&self, key: &SafetyKey) -> [u8; DATAGRAM_LEN] {
        let mut b = [0u8; DATAGRAM_LEN];
        b[0..4].copy_from_slice(&MAGIC);
        b[4] = match self.direction {
            Direction::Request => self.command.byte(),
            Direction::Ack => self.command.byte() | ACK_BIT,
        };
        b[8..16].copy_from_slice(&self.counter.to_le_bytes());
        b[16..24].copy_from_slice(&self.time_unix_ms.to_le_bytes());
        let tag = key.mac(&b[..SIGNED_LEN]).finalize().into_bytes();
        b[SIGNED_LEN..].copy_from_slice(&tag);
        b
    }

    /// Parses and authenticates `bytes` as a datagram of `direction`. The counter is not
    /// judged here (see [`check_counter`]).
    pub fn decode(
        bytes: &[u8],
        direction: Direction,
        key: &SafetyKey,
    ) -> Result<Datagram, Refusal> {
        if bytes.len() != DATAGRAM_LEN {
            return Err(Refusal::Length { len: bytes.len() });
        }
        if bytes[0..4] != MAGIC {
            return Err(Refusal::Magic);
        }
        let byte = bytes[4];
        let expected_ack = direction == Direction::Ack;
        let command = if (byte & ACK_BIT != 0) == expected_ack {
            Command::from_byte(byte & !ACK_BIT)
        } else {
            None
        };
        let Some(command) = command else {
            return Err(Refusal::Command { byte });
        };
        if bytes[5..8] != [0, 0, 0] {
            return Err(Refusal::Reserved);
        }
        key.mac(&bytes[..SIGNED_LEN])
            .verify_slice(&bytes[SIGNED_LEN..])
            .map_err(|_| Refusal::Tag)?;
        let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
        Ok(Datagram {
            command,
            direction,
            counter: u64_at(8),
            time_unix_ms: u64_at(16),
        })
    }
}

/// The replay rule: a request's counter must exceed the highest accepted for the key.
pub fn check_counter(counter: u64, high_water: u64) -> Result<(), Refusal> {
    if counter > high_water {
        Ok(())
    } else {
        Err(Refusal::Replayed {
            counter,
            high_water,
        })
    }
}

/// Why a datagram was refused. Refused datagrams are never answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// Not 56 bytes (truncated, padded, or not ours).
    #[error("length {len}, not {DATAGRAM_LEN} bytes")]
    Length { len: usize },
    /// The first four bytes are not `FDS1`.
    #[error("magic is not FDS1")]
    Magic,
    /// The command byte is not a request (1–3) — or, where an acknowledgement is expected,
    /// not 0x81–0x83.
    #[error("command byte {byte:#04x} is not one expected here")]
    Command { byte: u8 },
    /// Bytes 5..8 are not zero.
    #[error("reserved bytes 5..8 are not zero")]
    Reserved,
    /// The HMAC-SHA256 tag does not match (wrong key, or altered in transit).
    #[error("tag does not match the key")]
    Tag,
    /// The counter is not above the highest accepted (a replay, or a sender whose counter
    /// went back).
    #[error("counter {counter} is not above the highest accepted, {high_water}")]
    Replayed { counter: u64, high_water: u64 },
}

/// The kind of a [`Refusal`], without its data: what refusals are counted by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RefusalKind {
    /// [`Refusal::Length`].
    Length,
    /// [`Refusal::Magic`].
    Magic,
    /// [`Refusal::Command`].
    Command,
    /// [`Refusal::Reserved`].
    Reserved,
    /// [`Refusal::Tag`].
    Tag,
    /// [`Refusal::Replayed`].
    Replayed,
}

impl RefusalKind {
    /// Every kind, in check order.
    pub const ALL: [RefusalKind; 6] = [
        RefusalKind::Length,
        RefusalKind::Magic,
        RefusalKind::Command,
        RefusalKind::Reserved,
        RefusalKind::Tag,
        RefusalKind::Replayed,
    ];

    /// Index into [`RefusalKind::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

impl Refusal {
    /// Its kind.
    pub fn kind(&self) -> RefusalKind {
        match self {
            Refusal::Length { .. } => RefusalKind::Length,
            Refusal::Magic => RefusalKind::Magic,
            Refusal::Command { .. } => RefusalKind::Command,
            Refusal::Reserved => RefusalKind::Reserved,
            Refusal::Tag => RefusalKind::Tag,
            Refusal::Replayed { .. } => RefusalKind::Replayed,
        }
    }
}

/// The pre-shared key: 32 bytes, stored as 64 hex digits (the format of the link's
/// `--signing-key`).
#[derive(Clone, PartialEq, Eq)]
pub struct SafetyKey([u8; 32]);

impl std::fmt::Debug for SafetyKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SafetyKey(<secret>)")
    }
}

/// A key file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// It cannot be read (or its mode cannot be read).
    #[error("cannot read safety key file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Group or others may read or write it.
    #[error(
        "safety key file {path} has mode {mode:04o}: it must be readable by its owner only (chmod 600 {path})"
    )]
    Mode { path: PathBuf, mode: u32 },
    /// It was absent and could not be created.
    #[error("cannot create safety key file {path}: {detail}")]
    Create { path: PathBuf, detail: String },
    /// It does not hold 64 hex digits.
    #[error(
        "safety key file {path}: {detail}; it must hold 64 hex digits (head -c 32 /dev/urandom | xxd -p -c 64)"
    )]
    Format { path: PathBuf, detail: String },
}

impl SafetyKey {
    /// A key from its 32 bytes.
    #[cfg(test)]
    pub fn from_bytes(bytes: [u8; 32]) -> Self {
        SafetyKey(bytes)
    }

    /// Parses 64 hex digits, either case, surrounding whitespace ignored; `path` names the
    /// source in errors.
    pub fn from_hex(text: &str, path: &Path) -> Result<Self, KeyError> {
        let bad = |detail: String| KeyError::Format {
            path: path.into(),
            detail,
        };
        let hex = text.trim().as_bytes();
        if hex.len() != 64 {
            return Err(bad(format!(
                "found {} characters",
                text.trim().chars().count()
            )));
        }
        let digit = |i: usize| {
            (hex[i] as char)
                .to_digit(16)
                .ok_or_else(|| bad(format!("character {} is not a hex digit", i + 1)))
        };
        let mut key = [0u8; 32];
        for (i, b) in key.iter_mut().enumerate() {
            *b = ((digit(2 * i)? << 4) | digit(2 * i + 1)?) as u8;
        }
        Ok(SafetyKey(key))
    }

    /// Reads a key file, refusing one that group or others may read or write.
    pub fn load(path: &Path) -> Result<Self, KeyError> {
        let read = |source| KeyError::Read {
            path: path.into(),
            source,
        };
        let mode = std::fs::metadata(path).map_err(read)?.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(KeyError::Mode {
                path: path.into(),
                mode,
            });
        }
        let text = std::fs::read_to_string(path).map_err(read)?;
        Self::from_hex(&text, path)
    }

    /// Reads a key file, or creates one (mode 0600, 32 random bytes as 64 hex digits, its
    /// directory too) when absent; `true` when it was created.
    pub fn load_or_create(path: &Path) -> Result<(Self, bool), KeyError> {
        use std::io::Write as _;
        use std::os::unix::fs::OpenOptionsExt;
        match std::fs::symlink_metadata(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            _ => return Self::load(path).map(|k| (k, false)),
        }
        let create = |detail: String| KeyError::Create {
            path: path.into(),
            detail,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| create(format!("{}: {e}", dir.display())))?;
        }
        let mut raw = [0u8; 32];
        getrandom::fill(&mut raw).map_err(|e| create(format!("no randomness: {e}")))?;
        let text: String = raw.iter().map(|b| format!("{b:02x}")).collect();
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path)
            .map_err(|e| create(e.to_string()))?;
        f.write_all(format!("{text}\n").as_bytes())
            .and_then(|()| f.sync_all())
            .map_err(|e| create(e.to_string()))?;
        Ok((SafetyKey(raw), true))
    }

    /// A short fingerprint naming the key in state files and logs without revealing it:
    /// the first 8 bytes of SHA-256("flightd safety key id" ‖ key), hex.
    pub fn id(&self) -> String {
        use sha2::Digest;
        let d = sha2::Sha256::new()
            .chain_update(b"flightd safety key id")
            .chain_update(self.0)
            .finalize();
        d[..8].iter().map(|b| format!("{b:02x}")).collect()
    }

    fn mac(&self, data: &[u8]) -> HmacSha256 {
        let mut m = HmacSha256::new_from_slice(&self.0).expect("HMAC takes any key length");
        m.update(data);
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> SafetyKey {
        let mut k = [0u8; 32];
        for (i, b) in k.iter_mut().enumerate() {
            *b = i as u8;
        }
        SafetyKey(k)
    }

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    /// Known answers computed independently with Python's standard library, key = bytes
    /// 0x00..0x1f:
    ///
    /// ```text
    /// python3 -c "
    /// import hmac,hashlib,struct
    /// key=bytes(range(32))
    /// for cmd,ctr,t in [(1,1,1700000000000),(0x81,0x0102030405060708,1767225600123)]:
    ///     body=b'FDS1'+bytes([cmd,0,0,0])+struct.pack('<QQ',ctr,t)
    ///     print(cmd, body.hex(), hmac.new(key,body,hashlib.sha256).hexdigest())"
    /// ```
    #[test]
    fn the_tag_matches_an_independent_hmac_sha256() {
        let d = Datagram::request(Command::FullStop, 1, 1_700_000_000_000);
        let b = d.encode(&key());
        assert_eq!(
            hex(&b[..24]),
            "464453310100000001000000000000000068e5cf8b010000"
        );
        assert_eq!(
            hex(&b[24..]),
            "b8e8abe218f6e70355201b84f07ba84be7aabe3918e11909e01591520725c830"
        );
        assert_eq!(Datagram::decode(&b, Direction::Request, &key()), Ok(d));

        let a = Datagram::request(Command::FullStop, 0x0102030405060708, 0).ack(1_767_225_600_123);
        let b = a.encode(&key());
        assert_eq!(
            hex(&b[..24]),
            "464453318100000008070605040302017ba8da769b010000"
        );
        assert_eq!(
            hex(&b[24..]),
            "96d71c5f3f3ad353cfbb580d0de5c24930eed5c69676149b3d104fe5eb65edde"
        );
        assert_eq!(Datagram::decode(&b, Direction::Ack, &key()), Ok(a));
    }

    #[test]
    fn every_command_and_its_ack_round_trip() {
        for c in Command::ALL {
            let d = Datagram::request(c, 42 + c.byte() as u64, 7);
            let b = d.encode(&key());
            assert_eq!(b[4], c.byte());
            assert_eq!(Datagram::decode(&b, Direction::Request, &key()), Ok(d));
            let a = d.ack(9);
            let ab = a.encode(&key());
            assert_eq!(ab[4], c.byte() | 0x80);
            assert_eq!(Datagram::decode(&ab, Direction::Ack, &key()), Ok(a));
            assert_eq!(a.counter, d.counter);
            // A request is not an ack and an ack is not a request (no reflection).
            assert_eq!(
                Datagram::decode(&ab, Direction::Request, &key()),
                Err(Refusal::Command { byte: ab[4] })
            );
            assert_eq!(
                Datagram::decode(&b, Direction::Ack, &key()),
                Err(Refusal::Command { byte: b[4] })
            );
        }
    }

    #[test]
    fn each_refusal_is_named() {
        let good = Datagram::request(Command::Resume, 5, 1).encode(&key());
        let dec = |b: &[u8]| Datagram::decode(b, Direction::Request, &key());
        assert_eq!(dec(&good[..55]), Err(Refusal::Length { len: 55 }));
        assert_eq!(dec(&[]), Err(Refusal::Length { len: 0 }));
        let mut padded = good.to_vec();
        padded.push(0);
        assert_eq!(dec(&padded), Err(Refusal::Length { len: 57 }));
        let mut b = good;
        b[0] = b'G';
        assert_eq!(dec(&b), Err(Refusal::Magic));
        for byte in [0u8, 4, 0x7f, 0x80, 0x84, 0xff] {
            let mut b = good;
            b[4] = byte;
            assert_eq!(dec(&b), Err(Refusal::Command { byte }));
        }
        let mut b = good;
        b[6] = 1;
        assert_eq!(dec(&b), Err(Refusal::Reserved));
        let mut b = good;
        b[12] ^= 1;
        assert_eq!(dec(&b), Err(Refusal::Tag));
        let other = SafetyKey([7; 32]);
        assert_eq!(
            Datagram::decode(&good, Direction::Request, &other),
            Err(Refusal::Tag)
        );
        // A datagram whose fields are changed and re-tagged with another key.
        let forged = Datagram::request(Command::Resume, 6, 1).encode(&other);
        assert_eq!(dec(&forged), Err(Refusal::Tag));

        assert_eq!(check_counter(6, 5), Ok(()));
        assert_eq!(
            check_counter(5, 5),
            Err(Refusal::Replayed {
                counter: 5,
                high_water: 5
            })
        );
        assert_eq!(
            check_counter(4, 5).unwrap_err().kind(),
            RefusalKind::Replayed
        );
        assert_eq!(
            check_counter(0, 0).unwrap_err().kind(),
            RefusalKind::Replayed
        );
        for (i, k) in RefusalKind::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
    }

    #[test]
    fn a_flipped_bit_anywhere_is_refused() {
        for c in Command::ALL {
            let good = Datagram::request(c, u64::MAX - 3, 1_750_000_000_000).encode(&key());
            for bit in 0..DATAGRAM_LEN * 8 {
                let mut b = good;
                b[bit / 8] ^= 1 << (bit % 8);
                let r = Datagram::decode(&b, Direction::Request, &key());
                assert!(
                    r.is_err(),
                    "{} with bit {bit} flipped was accepted",
                    c.name()
                );
            }
        }
    }

    #[test]
    fn key_files_are_64_hex_digits_readable_by_the_owner_only() {
        let dir = std::env::temp_dir().join(format!("flightd-safety-key-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("k");
        std::fs::write(
            &path,
            "000102030405060708090a0b0c0d0e0f101112131415161718191A1B1C1D1E1F\n",
        )
        .unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(SafetyKey::load(&path).unwrap(), key());
        assert_eq!(format!("{:?}", key()), "SafetyKey(<secret>)");
        for mode in [0o644, 0o640, 0o604, 0o620] {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
            let e = SafetyKey::load(&path).unwrap_err().to_string();
            assert!(
                e.contains(&path.display().to_string())
                    && e.contains(&format!("{mode:04o}"))
                    && e.contains("chmod 600"),
                "{e}"
            );
        }
        let missing = SafetyKey::load(&dir.join("nope")).unwrap_err().to_string();
        assert!(missing.contains("nope"), "{missing}");
        let p = Path::new("k");
        assert!(
            SafetyKey::from_hex("abcd", p)
                .unwrap_err()
                .to_string()
                .contains("4 characters")
        );
        let e = SafetyKey::from_hex(&format!("0z{}", "0".repeat(62)), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("character 2 is not a hex digit"), "{e}");
        // Multi-byte characters are refused, not sliced through (64 bytes, fewer chars).
        let e = SafetyKey::from_hex(&format!("0é{}", "0".repeat(61)), p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a hex digit"), "{e}");
        let fresh = dir.join("sub/fresh.key");
        let (k, created) = SafetyKey::load_or_create(&fresh).unwrap();
        assert!(created);
        let mode = std::fs::metadata(&fresh).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(SafetyKey::load_or_create(&fresh).unwrap(), (k, false));
        assert_ne!(key().id(), SafetyKey([7; 32]).id());
        assert_eq!(key().id().len(), 16);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
