//! APPLE's learners, as the paper describes them: the feedback predictor's output ([`head`]),
//! discrete APPLE over a parameter library ([`discrete`]) and continuous APPLE over the
//! parameter box ([`continuous`]).

pub mod continuous;
pub mod discrete;
pub mod head;
