//! QUIC endpoints over TLS 1.3: the host's certificate is generated for each session; a student
//! checks the handshake's signature against it, pins its fingerprint when given one, and
//! otherwise relies on the code's proofs bound to it (`code`).

use crate::ClassroomError;
use crate::protocol::{ALPN, SERVER_NAME};
use quinn::crypto::rustls::{QuicClientConfig, QuicServerConfig};
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::CryptoProvider;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, PrivatePkcs8KeyDer, ServerName, UnixTime};
use rustls::{DigitallySignedStruct, SignatureScheme};
use std::sync::Arc;
use std::time::Duration;

/// ring's provider: classical key exchange (X25519) only. The post-quantum provider rustls now
/// recommends is aws-lc-rs, which builds AWS-LC with cmake for minutes on CI; a lesson's traffic
/// does not need to stay secret for decades.
#[allow(deprecated)]
fn provider() -> Arc<CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

fn tls_error(what: &'static str) -> impl Fn(rustls::Error) -> ClassroomError {
    move |source| ClassroomError::Tls { what, source }
}

/// How long a silent peer is kept, and how often each side says it is still there: a student
/// whose machine is switched off is seen gone within this time.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(10);
const KEEP_ALIVE: Duration = Duration::from_secs(2);

fn transport(receives_datagrams: bool) -> Arc<quinn::TransportConfig> {
    let mut transport = quinn::TransportConfig::default();
    transport
        .max_idle_timeout(Some(
            IDLE_TIMEOUT.try_into().expect("10 s is a valid timeout"),
        ))
        .keep_alive_interval(Some(KEEP_ALIVE))
        // The control stream and a few file fetches; nothing else is opened.
        .max_concurrent_bidi_streams(4u32.into())
        .max_concurrent_uni_streams(0u32.into());
    if !receives_datagrams {
        // quinn sends datagrams only where it could receive them; the host never reads the few
        // a student might send, and the oldest are dropped past this.
        transport.datagram_receive_buffer_size(Some(4096));
    }
    Arc::new(transport)
}

/// The host's server configuration and its certificate (DER) for this session.
pub fn server_config() -> Result<(quinn::ServerConfig, Vec<u8>), ClassroomError> {
    let generated = rcgen::generate_simple_self_signed(vec![SERVER_NAME.to_string()])
        .map_err(|e| ClassroomError::Certificate(e.to_string()))?;
    let cert = generated.cert.der().to_vec();
    let key = PrivateKeyDer::Pkcs8(PrivatePkcs8KeyDer::from(
        generated.signing_key.serialize_der(),
    ));
    let mut tls = rustls::ServerConfig::builder_with_provider(provider())
        .with_protocol_versions(&[&rustls::version::TLS13])
        .map_err(tls_error("choosing TLS 1.3"))?
        .with_no_client_auth()
        .with_single_cert(vec![CertificateDer::from(cert.clone())], key)
        .map_err(tls_error("using the session's certificate"))?;
    tls.alpn_protocols = vec![ALPN.to_vec()];
    let crypto =
        QuicServerConfig::try_from(tls).map_err(|e| ClassroomError::Certificate(e.to_string()))?;
    let mut config = quinn::ServerConfig::with_crypto(Arc::new(crypto));
    config.transport_config(transport(false));
    Ok((config, cert))
}

/// A student's client configuration; `pinned` is the fingerprint the host showed, when given.
pub fn client_config(pinned: Option<String>) -> Result<quinn::ClientConfig, ClassroomError> {
    let provider = provider();
    let verifier = Arc::new(SessionCertificate {
        pinned,
        provider: provider.clone(),
    });
    let mut tls = rustls::ClientConfig::builder_with_provider(provider)
        .with_protocol_versions(&[&rustls::version::TLS13])
        .map_err(tls_error("choosing TLS 1.3"))?
        .dangerous()
        .with_custom_certificate_verifier(verifier)
        .with_no_client_auth();
    tls.alpn_protocols = vec![ALPN.to_vec()];
    let crypto =
        QuicClientConfig::try_from(tls).map_err(|e| ClassroomError::Certificate(e.to_string()))?;
    let mut config = quinn::ClientConfig::new(Arc::new(crypto));
    config.transport_config(transport(true));
    Ok(config)
}

/// The certificate of the session's host: self-signed, so no authority vouches for it. The
/// handshake's signature is still checked (the host holds the certificate's key); the code's
/// proofs, bound to its fingerprint, say that it is the teacher's.
#[derive(Debug)]
struct SessionCertificate {
    pinned: Option<String>,
    provider: Arc<CryptoProvider>,
}

impl ServerCertVerifier for SessionCertificate {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        match &self.pinned {
            Some(pinned) if *pinned != crate::code::fingerprint(end_entity) => {
                Err(rustls::Error::General(format!(
                    "the host's certificate is not the one pinned (sha256 {})",
                    crate::code::fingerprint(end_entity)
                )))
            }
            _ => Ok(ServerCertVerified::assertion()),
        }
    }

    fn verify_tls12_signature(
        &self,
        _message: &[u8],
        _cert: &CertificateDer<'_>,
        _dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        Err(rustls::Error::PeerIncompatible(
            rustls::PeerIncompatible::Tls13RequiredForQuic,
        ))
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(
            message,
            cert,
            dss,
            &self.provider.signature_verification_algorithms,
        )
    }

    fn supported_verify_schemes(&self) -> Vec<SignatureScheme> {
        self.provider
            .signature_verification_algorithms
            .supported_schemes()
    }
}

/// The fingerprint of the certificate a connection's host presented.
pub fn peer_fingerprint(connection: &quinn::Connection) -> Option<String> {
    let identity = connection.peer_identity()?;
    let certs = identity.downcast::<Vec<CertificateDer<'static>>>().ok()?;
    certs.first().map(|c| crate::code::fingerprint(c))
}
