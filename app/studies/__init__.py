"""Studies run by the app: the execution backends (serial, process pool, Ray) and the API's study jobs."""
