"""Looking at converted sequences: rerun recordings (`record`), PNG/MP4 previews (`preview`), shared drawing."""
