# helpers: S = tmux session name
look() { tmux capture-pane -p -J -t "$S" -S -60 | grep -v '^\s*$' | tail -${1:-6}; }
# hold KEY SECONDS: a press then key repeats every 0.04 s, as a held key in a terminal
hold() { local k=$1 d=$2; local n=$(awk "BEGIN{print int($d/0.04)}"); for ((i=0;i<n;i++)); do tmux send-keys -t "$S" "$k"; sleep 0.04; done; }
tap() { tmux send-keys -t "$S" "$1"; }
# browser: send one command line to the daemon, wait for it to be done, show its result and the pane
bcmd() { local before=$(cut -d' ' -f1 /tmp/drv/out.txt 2>/dev/null); echo "$*" > /tmp/drv/cmd; for i in $(seq 200); do sleep 0.05; [ "$(cut -d' ' -f1 /tmp/drv/out.txt)" != "$before" ] && break; done; cat /tmp/drv/out.txt; }
