#!/usr/bin/env bash
# DDS Security material for a run of q followers (Fast DDS builtin plugins:
# PKI-DH authentication, Access-Permissions, AES-GCM-GMAC encryption):
#   DIR/identity_ca.pem          the identity CA (signs each robot's certificate)
#   DIR/permissions_ca.pem       the permissions CA (signs governance and permissions)
#   DIR/robot<j>/cert.pem key.pem  robot j's identity (CN=robot<j>,O=formation); the
#                                leader, robot 0, also runs the estimator and the recorder
#   DIR/governance.smime         every topic: join, read and write access control,
#                                discovery, liveliness and payload encrypted
#   DIR/robot<j>/permissions.smime  least privilege (below)
# Permissions: follower j may write only its own pose and observations (and
# its health and hello), read only its own commands, the leader's pose and its
# own (its camera), and the others' hellos. The leader may write every command, the leader input, estimates and
# setpoints, and read everything.
# Usage: make_security.sh DIR FOLLOWERS [--ca-name NAME]   (NAME: another CA, for tests)
set -euo pipefail
dir=$1 q=$2
ca_name=${4:-formation}
[[ ${3:-} == --ca-name || -z ${3:-} ]] || { echo "usage: $0 DIR FOLLOWERS [--ca-name NAME]" >&2; exit 2; }
mkdir -p "$dir"
cd "$dir"
days=3650
ec() { openssl ecparam -name prime256v1 -genkey -noout -out "$1" 2>/dev/null; }
self_signed() {  # key cert subject
  ec "$1"
  openssl req -new -x509 -sha256 -days $days -key "$1" -out "$2" -subj "$3" \
    -addext basicConstraints=critical,CA:TRUE -addext keyUsage=critical,keyCertSign,cRLSign,digitalSignature 2>/dev/null
}
self_signed identity_ca_key.pem identity_ca.pem "/O=$ca_name/CN=$ca_name identity CA"
self_signed permissions_ca_key.pem permissions_ca.pem "/O=$ca_name/CN=$ca_name permissions CA"
sign() { openssl smime -sign -text -in "$1" -out "$2" -signer permissions_ca.pem -inkey permissions_ca_key.pem; }

cat > governance.xml <<'XML'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_domain_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
XML
sign governance.xml governance.smime

topics() { for t in "$@"; do echo "            <topic>$t</topic>"; done; }
for ((j = 0; j <= q; j++)); do
  mkdir -p "robot$j"
  ec "robot$j/key.pem"
  openssl req -new -sha256 -key "robot$j/key.pem" -subj "/O=$ca_name/CN=robot$j" -out "robot$j/req.pem" 2>/dev/null
  openssl x509 -req -sha256 -days $days -in "robot$j/req.pem" -CA identity_ca.pem -CAkey identity_ca_key.pem \
    -CAcreateserial -out "robot$j/cert.pem" 2>/dev/null
  rm "robot$j/req.pem"
  if ((j == 0)); then
    publish=$(topics "formation/robot*/command" formation/leader_input formation/estimate formation/setpoint \
      formation/robot0/pose formation/robot0/observations formation/health formation/hello)
    subscribe=$(topics "formation/*")
  else
    publish=$(topics "formation/robot$j/pose" "formation/robot$j/observations" formation/health formation/hello)
    subscribe=$(topics "formation/robot$j/command" formation/robot0/pose "formation/robot$j/pose" formation/hello)
  fi
  cat > "robot$j/permissions.xml" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="robot$j">
      <subject_name>CN=robot$j,O=$ca_name</subject_name>
      <validity><not_before>2020-01-01T00:00:00</not_before><not_after>2035-01-01T00:00:00</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish>
          <topics>
$publish
          </topics>
        </publish>
        <subscribe>
          <topics>
$subscribe
          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
XML
  sign "robot$j/permissions.xml" "robot$j/permissions.smime"
done
rm -f identity_ca.srl
echo "security material for robots 0..$q in $dir"
