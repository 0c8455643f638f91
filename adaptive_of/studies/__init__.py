"""Studies over designs: baselines compared, Monte Carlo campaigns, benchmarks, the microcontroller replay."""
