"""What a run leaves behind: output folders, figures, Rerun recordings, videos."""
