"""V+ (Adept's robot language): locations, the program writer, the parser and the interpreter that runs it on the simulated arm."""
