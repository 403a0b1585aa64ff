//! The session code and what it proves. The host's certificate is self-signed and new for each
//! session, so the code is what both ends check: each side sends an HMAC of the certificate's
//! SHA-256 fingerprint keyed by the code. A student who does not know the code cannot make the
//! host's proof of them, a machine in between (whose certificate differs) cannot make either
//! side's, and the code never travels.

use ring::{digest, hmac, rand::SecureRandom};

/// Crockford's base 32: no I, L, O or U, so a code read aloud or off a projector is typed right.
const ALPHABET: &[u8; 32] = b"0123456789ABCDEFGHJKMNPQRSTVWXYZ";
/// 12 characters, 60 bits: far beyond what can be tried against a session in a lesson's time.
const CODE_CHARS: usize = 12;

/// A new random session code, `XXXX-XXXX-XXXX`.
pub fn new_code() -> String {
    let mut bytes = [0u8; CODE_CHARS];
    ring::rand::SystemRandom::new()
        .fill(&mut bytes)
        .expect("the system's random source works");
    let chars: Vec<char> = bytes
        .iter()
        .map(|b| ALPHABET[(b & 31) as usize] as char)
        .collect();
    chars
        .chunks(4)
        .map(|c| c.iter().collect::<String>())
        .collect::<Vec<_>>()
        .join("-")
}

/// A new random seat secret (128 bits, hex) for a student to keep while the session lasts.
pub fn new_seat_secret() -> String {
    let mut bytes = [0u8; 16];
    ring::rand::SystemRandom::new()
        .fill(&mut bytes)
        .expect("the system's random source works");
    hex(&bytes)
}

/// The code as both ends key their proofs: upper case, separators dropped, and the letters
/// Crockford reads as digits (O as 0, I and L as 1) mapped.
pub fn canonical(code: &str) -> String {
    code.chars()
        .filter(|c| !matches!(c, '-' | ' ' | '_'))
        .map(|c| match c.to_ascii_uppercase() {
            'O' => '0',
            'I' | 'L' => '1',
            other => other,
        })
        .collect()
}

/// Lower-case hex of the SHA-256 of a certificate (DER).
pub fn fingerprint(certificate_der: &[u8]) -> String {
    hex(digest::digest(&digest::SHA256, certificate_der).as_ref())
}

/// Which end makes a proof: each signs a different message, so one cannot be replayed as the other.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Host,
    Student,
}

/// The proof that `role` knows `code`, bound to the session's certificate.
pub fn proof(code: &str, role: Role, fingerprint: &str) -> String {
    let key = hmac::Key::new(hmac::HMAC_SHA256, canonical(code).as_bytes());
    let label = match role {
        Role::Host => "medxr-classroom host",
        Role::Student => "medxr-classroom student",
    };
    let mut ctx = hmac::Context::with_key(&key);
    ctx.update(label.as_bytes());
    ctx.update(fingerprint.as_bytes());
    hex(ctx.sign().as_ref())
}

/// Whether `given` is `role`'s proof of `code` (compared in constant time).
pub fn verify(code: &str, role: Role, fingerprint: &str, given: &str) -> bool {
    let expected = proof(code, role, fingerprint);
    expected.len() == given.len()
        && expected
            .bytes()
            .zip(given.bytes())
            .fold(0u8, |acc, (a, b)| acc | (a ^ b))
            == 0
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(digest::digest(&digest::SHA256, bytes).as_ref())
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_twelve_crockford_characters_in_three_groups() {
        let a = new_code();
        assert_eq!(a.len(), 14);
        assert_eq!(a.matches('-').count(), 2);
        assert!(canonical(&a).bytes().all(|c| ALPHABET.contains(&c)));
        assert_ne!(a, new_code(), "two sessions get two codes");
    }

    #[test]
    fn a_code_typed_loosely_proves_the_same() {
        let fp = fingerprint(b"certificate");
        let code = "K7Q0-4MZ1-ABCD";
        let p = proof(code, Role::Student, &fp);
        assert!(verify("k7qo 4mzl abcd", Role::Student, &fp, &p));
        assert!(!verify("K7Q0-4MZ1-ABCE", Role::Student, &fp, &p));
        assert!(
            !verify(code, Role::Host, &fp, &p),
            "a student's proof is not a host's"
        );
        let other = fingerprint(b"another certificate");
        assert!(
            !verify(code, Role::Student, &other, &p),
            "bound to the certificate"
        );
    }

    #[test]
    fn fingerprints_are_sha256() {
        assert_eq!(
            fingerprint(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
