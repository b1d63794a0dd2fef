//! Development binary: `tmnet-lite-train <start|resume|export|eval|plot> ...` (the same commands
//! as `tmnet-lite train ...`).

use clap::Parser;

#[derive(Parser, Debug)]
#[command(name = "tmnet-lite-train", about = "Train tmnet-lite models (burn 0.22, Flex CPU backend)")]
struct Cli {
    #[command(flatten)]
    args: tmnet_lite_train::TrainArgs,
}

fn main() -> anyhow::Result<()> {
    tmnet_lite_train::run(Cli::parse().args)
}
