"""The statistics, one `.sql` file each under `<family>/`; installed as the package `vpr_analytics.sql`
(see setup.py), so no file here is ever found by a path relative to a checkout."""
