"""tdcqp_bringup: Launcher, launch file, scenarios, bag recorder and report of tdcqp."""
