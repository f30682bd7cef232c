//! Covariance steering: the per-mode QP of Eqs. 7-12 and the feedback covariance-steering SDP.

pub mod covsteer;
pub mod dense;
pub mod qp;
