#!/usr/bin/env bash
# The secure profile's certificates made with the openssl command, for a lab that keeps its own
# certificate authority (`arena certs DIR` makes the same files in-process, with passwords and
# Zenoh configuration files, and writes no CA key): docs/design.md §8.3.
#
#   scripts/make-certs.sh DIR [ROBOTS] [NAME...]
#
# DIR gets (0600 files, 0700 directory): ca.pem and ca.key (the authority: keep ca.key offline,
# it signs certificates), server.pem/server.key (valid for the NAMEs agents reach the server by:
# IP addresses or DNS names, default 127.0.0.1 and localhost), and per user robot_0 …
# robot_<ROBOTS-1> and viewer a client certificate <user>.pem/<user>.key whose common name is
# the user (its identity under `arena serve --secure … --mtls`). ECDSA P-256 keys, 365 days.
set -euo pipefail
dir=${1:?usage: make-certs.sh DIR [ROBOTS] [NAME...]}
robots=${2:-2}
names=("${@:3}")
if [ ${#names[@]} -eq 0 ]; then names=(127.0.0.1 localhost); fi
days=365
umask 077
mkdir -p "$dir"
chmod 700 "$dir"
cd "$dir"

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }
serial() { echo "0x$(openssl rand -hex 16)"; }

key ca.key
openssl req -x509 -new -key ca.key -sha256 -days "$days" -set_serial "$(serial)" \
    -subj "/CN=Arena certificate authority $(openssl rand -hex 4)" \
    -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" -out ca.pem

# leaf FILE COMMON_NAME EXTENSIONS: FILE.key and FILE.pem signed by the authority.
leaf() {
    key "$1.key"
    openssl req -new -key "$1.key" -subj "/CN=$2" -out "$1.csr"
    printf '%b' "$3" > "$1.ext"
    openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -set_serial "$(serial)" \
        -days "$days" -sha256 -extfile "$1.ext" -out "$1.pem" 2>/dev/null
    rm -f "$1.csr" "$1.ext"
}

san=""
for name in "${names[@]}"; do
    if [[ $name =~ ^[0-9.]+$ || $name == *:* ]]; then san+="IP:$name,"; else san+="DNS:$name,"; fi
done
common="basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\nauthorityKeyIdentifier=keyid\n"
leaf server "Arena server" "${common}extendedKeyUsage=serverAuth\nsubjectAltName=${san%,}\n"
users=(viewer)
for ((k = 0; k < robots; k++)); do users+=("robot_$k"); done
for user in "${users[@]}"; do
    leaf "$user" "$user" "${common}extendedKeyUsage=clientAuth\n"
done
echo "certificates in $dir for ${names[*]}; users ${users[*]}"
