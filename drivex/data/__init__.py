"""Datasets: DADA-2000 (and drivex's synthetic benchmark in its layout), DAD, and pre-processing."""
