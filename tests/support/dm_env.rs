//! One dm_env_rpc connection to the real server: a `Process` stream, one request and its
//! one response at a time. The files that use it add the requests they need.

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Streaming;

use territory::grpc::dm_pb::environment_client::EnvironmentClient;
use territory::grpc::dm_pb::{
    self as dm, environment_request::Payload as Req, environment_response::Payload as Res,
};

use super::Server;

/// One dm_env_rpc connection.
pub struct Conn {
    pub tx: mpsc::Sender<dm::EnvironmentRequest>,
    pub rx: Streaming<dm::EnvironmentResponse>,
}

impl Conn {
    pub async fn open(server: &Server) -> Conn {
        let mut client = EnvironmentClient::connect(server.grpc.clone())
            .await
            .expect("connect");
        let (tx, rx) = mpsc::channel(4);
        let rx = client
            .process(ReceiverStream::new(rx))
            .await
            .expect("Process")
            .into_inner();
        Conn { tx, rx }
    }

    /// Sends one request and reads its one response.
    pub async fn send(&mut self, payload: Req) -> Res {
        self.tx
            .send(dm::EnvironmentRequest {
                payload: Some(payload),
            })
            .await
            .expect("send");
        let r = self.rx.message().await.expect("a response").expect("open");
        r.payload.expect("a payload")
    }
}
