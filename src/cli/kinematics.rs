use super::CliError;

#[derive(clap::Args)]
pub struct Args {}

pub fn main(_args: Args) -> Result<(), CliError> {
    Err(CliError::runtime("not built yet"))
}
