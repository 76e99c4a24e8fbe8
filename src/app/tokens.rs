//! Credentials the server issues: seat tokens of remote match seats and tokens of remote
//! tournament entrants. A token is 128 random bits from the operating system, shown once
//! to whoever asked for the seat; the server keeps only its SHA-256 (in memory for
//! comparisons, in the store so that a token it issued is known after its match closed or
//! the server restarted). Comparisons run in constant time, and tokens are never logged.
//!
//! A refused token gets one answer everywhere: 401 `missing_token` without one, 401
//! `invalid_token` (RFC 6750) for one the server never issued, 403 `wrong_token` for one it
//! issued for another match, seat or tournament.

use sha2::{Digest, Sha256};

use super::error::{AppError, ErrorCode, ErrorKind};
use super::{App, random_hex};
use crate::store::TokenRecord;

/// The SHA-256 of a token.
pub type TokenHash = [u8; 32];

/// The hash of `token`.
pub fn hash(token: &str) -> TokenHash {
    Sha256::digest(token.as_bytes()).into()
}

/// Whether two hashes are equal, in constant time.
pub fn same(a: &TokenHash, b: &TokenHash) -> bool {
    bool::from(subtle::ConstantTimeEq::ct_eq(&a[..], &b[..]))
}

/// A new token and its hash.
pub fn issue() -> (String, TokenHash) {
    let token = random_hex(16);
    let h = hash(&token);
    (token, h)
}

/// The record that makes a token known to the store.
pub fn record(hash: &TokenHash, owner: &str, unix_ms: i64) -> TokenRecord {
    TokenRecord {
        hash: hex::encode(hash),
        owner: owner.into(),
        created_at_ms: unix_ms,
    }
}

/// Why a token does not open what it was sent to.
#[derive(Debug, PartialEq, Eq)]
pub enum Refused {
    /// No token was sent.
    Missing,
    /// A token that opens nothing here (its hash, to tell whether the server issued it).
    NotHere(TokenHash),
}

impl App {
    /// Whether a caller may change what an owner token opens (a tournament, a training):
    /// the operator's admin token when the server has one, or the owner token the creation
    /// returned, whose hash (hex) is `owner_hash` (`None` for a record from before owner
    /// tokens: only the operator may change it). `what` names it in the refusal.
    pub(crate) async fn check_owner(
        &self,
        owner_hash: Option<&str>,
        admin: Option<&str>,
        token: Option<&str>,
        what: &str,
    ) -> Result<(), AppError> {
        if let (Some(_), Some(_)) = (admin, &self.inner.config.admin_token) {
            return self.check_admin(admin);
        }
        let Some(token) = token.filter(|t| !t.is_empty()) else {
            return Err(AppError::new(
                ErrorKind::Unauthenticated,
                ErrorCode::MissingToken,
                format!(
                    "changing {what} needs its owner token (the `owner_token` its creation \
                     returned) as Authorization: Bearer <token> (REST) or authorization \
                     metadata (gRPC), or the operator's x-admin-token"
                ),
            ));
        };
        let given = hash(token);
        let owns = owner_hash
            .and_then(|h| hex::decode(h).ok())
            .and_then(|h| TokenHash::try_from(h.as_slice()).ok())
            .is_some_and(|want| same(&want, &given));
        if owns {
            Ok(())
        } else {
            Err(self.refused(Refused::NotHere(given), what).await)
        }
    }

    /// The error for a refused token: 401 `missing_token`, 401 `invalid_token` or 403
    /// `wrong_token`. `what` names what the token was sent to (`this match`, ...).
    pub(crate) async fn refused(&self, refused: Refused, what: &str) -> AppError {
        let hash = match refused {
            Refused::Missing => {
                return AppError::new(
                    ErrorKind::Unauthenticated,
                    ErrorCode::MissingToken,
                    "send the token: Authorization: Bearer <token> (REST) or authorization metadata (gRPC)",
                );
            }
            Refused::NotHere(hash) => hash,
        };
        match self.inner.store.token_known(&hex::encode(hash)).await {
            Ok(true) => AppError::new(
                ErrorKind::PermissionDenied,
                ErrorCode::WrongToken,
                format!("this token was issued for something else; it gives no access to {what}"),
            ),
            Ok(false) => AppError::new(
                ErrorKind::Unauthenticated,
                ErrorCode::InvalidToken,
                "this server never issued this token; use the token of the seat or entrant \
                 the creation reply gave",
            ),
            Err(e) => e.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_new_and_hashes_compare() {
        let (a, ha) = issue();
        let (b, hb) = issue();
        assert_ne!(a, b);
        assert_eq!(a.len(), 32);
        assert!(same(&ha, &hash(&a)));
        assert!(!same(&ha, &hb));
        assert_eq!(record(&ha, "m_1", 5).hash, hex::encode(hash(&a)));
    }
}
