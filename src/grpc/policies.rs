//! `territory.v1.Policies`: the server's opponents, their documents and uploads.

use tonic::{Request, Response, Status};

use crate::app::{App, AppError};

use super::detached;
use super::error::{operator, reply};
use super::pb::{self, policies_server::Policies};

/// The Policies service over the use cases.
pub(crate) struct PoliciesService {
    /// The use cases.
    app: App,
}

impl PoliciesService {
    pub(crate) fn new(app: App) -> Self {
        PoliciesService { app }
    }
}

#[tonic::async_trait]
impl Policies for PoliciesService {
    async fn list_policies(
        &self,
        _request: Request<pb::ListPoliciesRequest>,
    ) -> Result<Response<pb::ListPoliciesResponse>, Status> {
        let policies = self
            .app
            .list_policies()
            .into_iter()
            .map(Into::into)
            .collect();
        reply(Ok(pb::ListPoliciesResponse { policies }))
    }

    async fn get_policy(
        &self,
        request: Request<pb::GetPolicyRequest>,
    ) -> Result<Response<pb::GetPolicyResponse>, Status> {
        let id = request.into_inner().policy;
        let result =
            self.app
                .policy_document(&id)
                .await
                .map(|(view, document)| pb::GetPolicyResponse {
                    policy: Some(view.into()),
                    document_json: document,
                });
        reply(result)
    }

    async fn upload_policy(
        &self,
        request: Request<pb::UploadPolicyRequest>,
    ) -> Result<Response<pb::UploadPolicyResponse>, Status> {
        let result = async {
            let admin = operator(&self.app, request.metadata())?;
            let r = request.into_inner();
            let app = self.app.clone();
            let view = detached(async move {
                app.upload_policy(&r.name, &r.document_json, admin.as_deref())
                    .await
            })
            .await?;
            Ok::<_, AppError>(pb::UploadPolicyResponse {
                policy: Some(view.into()),
            })
        }
        .await;
        reply(result)
    }
}
