<?xml version="1.0"?>
<!DOCTYPE plan [
  <!ENTITY secret SYSTEM "file:///etc/passwd">
]>
<plan name="Exfiltrate" version="1">
  <goal name="Mission" description="&secret;">
    <operation><hold duration="1"/></operation>
  </goal>
</plan>
