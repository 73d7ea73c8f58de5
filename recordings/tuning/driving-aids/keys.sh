# helpers (as recordings/driving-aids/keys.sh); S = tmux session name
look() { tmux capture-pane -p -J -t "$S" -S -60 | grep -v '^\s*$' | tail -${1:-6}; }
# count of trial ends on the screen ("  grasped cube N: ..." or "  time is up ...")
ntrials() { tmux capture-pane -p -J -t "$S" -S -2000 | grep -c '^  grasped cube\|^  time is up' ; }
# hold KEY SECONDS: a press then key repeats every 0.04 s, as a held key in a terminal;
# lets go early (stops sending) when the screen shows that the trial ended, as a person
# lets go of a key when the gripper closes (checked every 2nd repeat)
hold() { local k=$1 d=$2; local n=$(awk "BEGIN{print int($d/0.04)}"); local t0=$(ntrials);
  for ((i=0;i<n;i++)); do tmux send-keys -t "$S" "$k"; sleep 0.04;
    if (( i % 2 == 1 )) && [ "$(ntrials)" != "$t0" ]; then echo "(let go: trial ended)"; break; fi; done; }
tap() { tmux send-keys -t "$S" "$1"; }
