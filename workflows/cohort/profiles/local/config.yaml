# On this machine: every core, failed jobs do not stop the rest, half-written outputs redone.
cores: all
keep-going: true
rerun-incomplete: true
printshellcmds: true
