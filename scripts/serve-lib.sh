# Sourced by the benchmark scripts: `serve NAME BIN DIR` starts BIN's server on ephemeral
# ports with the SQLite file DIR/NAME.db (its log DIR/NAME.log), appends its pid to the
# array `pids`, and sets `http` and `grpc` once it answers /readyz (exits if it never does).
serve() {
  "$2" serve --http 127.0.0.1:0 --grpc 127.0.0.1:0 --db "sqlite://$3/$1.db" >"$3/$1.log" 2>&1 &
  pids+=($!)
  http="" grpc=""
  for _ in $(seq 1 150); do
    line=$(grep -m1 -o 'listening http=[^ ]* grpc=[^ ]*' "$3/$1.log" | sed 's/\x1b\[[0-9;]*m//g' || true)
    http=$(echo "$line" | sed -n 's/.*http=\([^ ]*\).*/\1/p')
    grpc=$(echo "$line" | sed -n 's/.*grpc=\([^ ]*\).*/\1/p')
    if [ -n "$http" ] && [ -n "$grpc" ] && curl -sf "http://$http/readyz" >/dev/null; then
      return
    fi
    sleep 0.2
  done
  echo "the $1 server did not start:" >&2
  cat "$3/$1.log" >&2
  exit 1
}
