"""What users run and what it makes: the command line, the HTML report, the figures, the video, the live viewer
and the sweeps. Each calls the library below it."""
