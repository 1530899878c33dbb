"""Charts (altair) and the offline HTML report built from the lake's result tables."""
