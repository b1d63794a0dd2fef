//! `tmnet-lite train ...` (feature `train`): the trainer crate's commands.

use crate::exit::{CliError, CliResult, Code};

pub fn run(a: &tmnet_lite_train::TrainArgs) -> CliResult<Code> {
    tmnet_lite_train::run(a.clone()).map_err(|e| CliError::new(Code::Failure, e))?;
    Ok(Code::Ok)
}
